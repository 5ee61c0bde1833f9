"""Benchmark of the node's background surrogate build (not a test).

Against the real ``tyre_wave_node`` in a subprocess (own ROS domain, LOCALHOST):

* start-up: seconds until /diagnostics reports ``surrogate_state: ready``;
* service round trips on a **new** 1024-frequency grid in 0-3 kHz each call, with
  the surrogate ready, against the **repeated** grid (node cache), p50/p99;
* traffic of spectra (1024 bins on one grid, 50/s) and service requests (a new
  1024 grid each, 5/s), first 5 s without a build (baseline), then from a
  parameter change (pressure) until the new surrogate is ready: seconds from the
  change to ``ready`` (client-observed and node-reported), spectra lost, and the
  largest and p99 latency of spectra and requests in both phases (target: none
  lost, none delayed over 100 ms).

Usage: ``.venv/bin/python bench/bench_surrogate_node.py [--json FILE]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node import Client, start_node  # noqa: E402
from ros_env import reserve_domain, stop  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', metavar='FILE')
    parser.add_argument('--calls', type=int, default=60, help='service calls per mode (default 60)')
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    result: dict = {}
    with contextlib.ExitStack() as stack:
        domain = reserve_domain(stack)
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from std_msgs.msg import Header

        from tyre_wave_interfaces.msg import DisplacementSpectrum, HubForceSpectrum
        from tyre_wave_interfaces.srv import GetDynamicStiffness
        from tyre_wave_ros.ros.qos import spectrum_qos

        log = Path(tempfile.mkstemp(prefix='tyre_wave_bench_sur_', suffix='.log')[1])
        t_start = time.perf_counter()
        proc = start_node(log)
        client = Client()
        node, ex = client.node, client.executor
        diags: list[tuple[float, dict]] = []
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
            (time.perf_counter(), {kv.key: kv.value for kv in s.values}) for s in m.status), 50)
        received: dict[int, float] = {}
        node.create_subscription(HubForceSpectrum, '/hub/force_spectrum',
                                 lambda m: received.setdefault(m.header.stamp.sec, time.perf_counter()),
                                 spectrum_qos(1000))
        pub = node.create_publisher(DisplacementSpectrum, '/contact_patch/displacement_spectrum', spectrum_qos(1000))
        cli = node.create_client(GetDynamicStiffness, '/get_dynamic_stiffness')
        setp = node.create_client(SetParameters, '/tyre_wave_node/set_parameters')
        try:
            if not cli.wait_for_service(timeout_sec=60.0) or not setp.wait_for_service(timeout_sec=60.0):
                raise SystemExit('bench: node services not available')

            def spin_until(pred, timeout):
                end = time.perf_counter() + timeout
                while not pred() and time.perf_counter() < end:
                    ex.spin_once(timeout_sec=0.01)
                return pred()

            def ready_for(pressure_text):
                return next((t for t, v in diags if v.get('surrogate_state') == 'ready'
                             and pressure_text in v.get('tyre', '')), None)

            spin_until(lambda: ready_for('P=2 bar') is not None, 120.0)
            result['start_to_ready_s'] = (ready_for('P=2 bar') or float('nan')) - t_start
            ready_diag = next(v for t, v in diags if v.get('surrogate_state') == 'ready')
            result['node_build_time_s'] = float(ready_diag['surrogate_build_time_s'])
            result['samples'] = int(ready_diag['surrogate_samples'])
            result['certified_bound'] = float(ready_diag['surrogate_certified_bound'])

            rng = np.random.default_rng(5)

            def call(freqs):
                req = GetDynamicStiffness.Request(frequencies_hz=freqs.tolist(), quantity='hub_force_per_displacement')
                t0 = time.perf_counter()
                fut = cli.call_async(req)
                spin_until(fut.done, 30.0)
                if not fut.done() or not fut.result().success:
                    raise SystemExit('bench: request failed')
                return time.perf_counter() - t0

            fixed = np.sort(rng.uniform(0, 3000, 1024))
            call(fixed)
            warm = [call(fixed) for _ in range(args.calls)]
            new = [call(np.sort(rng.uniform(0, 3000, 1024))) for _ in range(args.calls)]
            result['service_1024_ms'] = {
                'repeated_grid_p50': 1e3 * float(np.median(warm)),
                'repeated_grid_p99': 1e3 * float(np.percentile(warm, 99)),
                'new_grid_p50': 1e3 * float(np.median(new)), 'new_grid_p99': 1e3 * float(np.percentile(new, 99))}

            spectrum_grid = np.sort(rng.uniform(0, 3000, 1024))
            stamp = [1000]

            def traffic(seconds, until=None):
                """Spectra on one grid at 50/s and requests on a new 1024 grid at 5/s; latencies (s)."""
                sent: dict[int, float] = {}
                request_lat: list[float] = []
                start = time.perf_counter()
                next_spec = next_req = start
                while time.perf_counter() < start + seconds and not (until and until()):
                    now = time.perf_counter()
                    if now >= next_spec:
                        stamp[0] += 1
                        msg = DisplacementSpectrum(header=Header(stamp=Time(sec=stamp[0], nanosec=0), frame_id='b'))
                        msg.frequencies_hz = spectrum_grid.tolist()
                        msg.displacement_m.real = [1e-4] * spectrum_grid.size
                        msg.displacement_m.imag = [0.0] * spectrum_grid.size
                        sent[stamp[0]] = time.perf_counter()
                        pub.publish(msg)
                        next_spec += 0.02
                    if now >= next_req:
                        request_lat.append(call(np.sort(rng.uniform(0, 3000, 1024))))
                        next_req += 0.2
                    ex.spin_once(timeout_sec=0.002)
                spin_until(lambda: all(k in received for k in sent), 10.0)
                lat = [received[k] - t for k, t in sent.items() if k in received]
                return {'spectra_sent': len(sent), 'spectra_lost': len(sent) - len(lat),
                        'spectrum_latency_max_ms': 1e3 * max(lat), 'spectrum_latency_p99_ms':
                        1e3 * float(np.percentile(lat, 99)), 'requests': len(request_lat),
                        'request_latency_max_ms': 1e3 * max(request_lat),
                        'request_latency_p99_ms': 1e3 * float(np.percentile(request_lat, 99))}

            result['baseline_no_build'] = traffic(5.0)
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.7e5)
            fut = setp.call_async(SetParameters.Request(parameters=[Parameter(name='pressure_pa', value=value)]))
            t_change = time.perf_counter()
            spin_until(fut.done, 30.0)
            during = traffic(30.0, until=lambda: ready_for('P=1.7 bar') is not None)
            ready_at = ready_for('P=1.7 bar')
            node_ready = next((v for t, v in diags if v.get('surrogate_state') == 'ready'
                               and 'P=1.7 bar' in v.get('tyre', '')), {})
            result['during_build'] = during | {
                'change_to_ready_client_s': (ready_at - t_change) if ready_at else None,
                'change_to_ready_node_reported_s': float(node_ready.get('surrogate_ready_after_request_s', 'nan'))}
        finally:
            client.close()
            stop(proc)
            log.unlink(missing_ok=True)
    print(f'tyre_wave_node surrogate benchmark: {platform.node()}, {os.cpu_count()} cores, ROS_DOMAIN_ID {domain}; '
          f'1-min load before/after {load_before:.2f}/{os.getloadavg()[0]:.2f} (shared machine: as measured)')
    print(json.dumps(result, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
