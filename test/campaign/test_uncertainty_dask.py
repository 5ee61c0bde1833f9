"""Monte Carlo prediction bands on a real Dask cluster: the same bands as in one process for the same seed.

The cluster is real: a ``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1 (free ports, one thread each, no dashboard), started from this venv
with their working folder elsewhere.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers.bag import run_cli
from tyre_wave_ros.campaign.uncertainty import run_monte_carlo_on_dask
from tyre_wave_ros.model import quantities
from tyre_wave_ros.model.fitting import Measurement, fit_tyre
from tyre_wave_ros.model.parameters import default_tyre, dump_tyre_yaml
from tyre_wave_ros.model.prediction_bands import QuantityResponse, monte_carlo_bands, run_monte_carlo
from tyre_wave_ros.model.uncertainty import uncertainty_yaml

pytestmark = [pytest.mark.slow, pytest.mark.long]

BIN = Path(sys.executable).parent
HUB = 'hub_force_per_displacement'


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """Start ``dask scheduler`` and two ``dask worker`` on 127.0.0.1; yield the scheduler's address."""
    elsewhere = tmp_path_factory.mktemp('worker_cwd')
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    quiet = {'cwd': elsewhere, 'stdout': subprocess.DEVNULL, 'stderr': subprocess.DEVNULL}
    procs = [subprocess.Popen([str(BIN / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--no-dashboard', '--no-show'], **quiet)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen([str(BIN / 'dask'), 'worker', address, '--nthreads', '1', '--no-nanny',
                                           '--no-dashboard', '--host', '127.0.0.1', '--worker-port',
                                           str(_free_port()), '--name', f'w{i}'], **quiet))
        from dask.distributed import Client

        with Client(address, timeout='60s') as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for group in (procs[1:], procs[:1]):       # the workers first: they then leave at once
            for p in group:
                if p.poll() is None:
                    p.terminate()
            for p in group:
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


@pytest.fixture(scope='module')
def fit():
    """Fit two parameters to a noisy hub-force measurement of the default tyre."""
    truth = default_tyre()
    f = np.geomspace(10.0, 1000.0, 30)
    noise = np.random.default_rng(5).normal(0.0, 0.3, f.size)
    measured = Measurement(HUB, f, quantities.evaluate(HUB, truth, f)[0] * 10 ** (noise / 20))
    return fit_tyre(truth, [measured], ['pressure_pa', 'sidewall.shear_modulus_pa'])


def test_monte_carlo_on_two_workers_is_the_one_process_result(cluster, fit):
    response = QuantityResponse(HUB, np.geomspace(20.0, 2000.0, 25))
    local = run_monte_carlo(response, fit.tyre, fit.uncertainty, 100, seed=7)
    remote = run_monte_carlo_on_dask(response, fit.tyre, fit.uncertainty, 100, seed=7, workers=None,
                                     scheduler=cluster, quiet=True)
    np.testing.assert_array_equal(remote.draws, local.draws)
    np.testing.assert_array_equal(remote.values, local.values)
    a = monte_carlo_bands(local, response(fit.tyre), 0.95)
    b = monte_carlo_bands(remote, response(fit.tyre), 0.95)
    for name, column in a.columns().items():
        np.testing.assert_array_equal(b.columns()[name], column, err_msg=name)
    # Another seed, other bands: the comparison above can fail.
    other = run_monte_carlo_on_dask(response, fit.tyre, fit.uncertainty, 100, seed=8, workers=None,
                                    scheduler=cluster, quiet=True)
    assert not np.array_equal(other.values, local.values)


def test_cli_scheduler_gives_the_bands_of_one_process(cluster, fit, tmp_path):
    path = tmp_path / 'fitted.yaml'
    dump_tyre_yaml(fit.tyre, path)
    with path.open('a', encoding='utf-8') as stream:
        stream.write(uncertainty_yaml(fit.uncertainty))
    args = ['stiffness', '--uncertainty', str(path), '--quantity', HUB, '--log-range', '20', '2000', '12',
            '--format', 'json', '--uncertainty-method', 'montecarlo', '--samples', '80', '--seed', '3']
    alone = run_cli(*args)
    assert alone.returncode == 0, alone.stderr
    spread = run_cli(*args, '--scheduler', cluster, timeout=300)
    assert spread.returncode == 0, spread.stderr
    assert 'Monte Carlo: 80 tyres (seed 3) on 2 Dask worker(s)' in spread.stderr
    assert json.loads(spread.stdout) == json.loads(alone.stdout)
