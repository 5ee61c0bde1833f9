"""Work spread over many processes with Dask: bag campaigns and multi-start fits.

:mod:`.engine` starts or joins a Dask cluster (with :mod:`.engine_plugins` on
its workers), :mod:`.bags` validates many bags as tasks with the same function
as ``tyre-wave validate``, :mod:`.fits` runs the independent fits of a
multi-start, :mod:`.plots` draws a campaign's summary.  It may import bag/,
ros.conversions, model/, signal/, plotting, core/ and process/, plus Dask;
only cli/ imports it, and Dask is imported nowhere else in the package.
"""
