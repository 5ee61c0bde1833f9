"""The real node executable over real DDS: starts, serves, rejects bad input, stops cleanly on SIGINT."""

from __future__ import annotations

import numpy as np
import pytest

from helpers.node import call, wait_for_service
from helpers.paths import DEFAULT_CONFIG

pytestmark = pytest.mark.ros


def _client(context: object, name: str):
    from rclpy.node import Node

    from tyre_wave_interfaces.srv import GetDynamicStiffness

    node = Node('smoke_client', context=context, start_parameter_services=False)
    return node, node.create_client(GetDynamicStiffness, name), GetDynamicStiffness


def test_node_serves_rejects_unknown_quantity_and_stops_cleanly(rclpy_context, start_node):
    from tyre_wave_ros.model import quantities

    proc = start_node('--params-file', str(DEFAULT_CONFIG), surrogate=True)     # as users start it
    node, client, srv = _client(rclpy_context, proc.service_name())
    try:
        wait_for_service(node, client, proc)

        bad = call(node, client, srv.Request(frequencies_hz=[10.0, 100.0], quantity='no_such_quantity'))
        assert bad.success is False
        assert "unknown quantity 'no_such_quantity'" in bad.message
        for name in quantities.names():
            assert name in bad.message, f'known quantity {name} not listed in: {bad.message}'

        # The node keeps serving after a bad request.
        empty = call(node, client, srv.Request(frequencies_hz=[], quantity='no_such_quantity'))
        assert empty.success is False
        names = quantities.names()
        if names:
            good = call(node, client, srv.Request(frequencies_hz=[50.0, 5.0], quantity=names[0]))
            assert good.success, good.message
            assert list(good.frequencies_hz) == [50.0, 5.0]
            assert len(good.value.real) == len(good.value.imag) == 2
            assert np.all(np.isfinite(good.value.real))
    finally:
        node.destroy_node()
    rc = proc.stop()
    out = proc.output()
    assert rc == 0, out
    assert 'Traceback' not in out, out
    # One line at start-up names the tyre and the service.
    start_lines = [line for line in out.splitlines() if 'loaded tyre' in line]
    assert len(start_lines) == 1, out
    assert 'Tables 2 and 3' in start_lines[0] and '/get_dynamic_stiffness' in start_lines[0]


def test_node_refuses_bad_params_file_with_one_line(start_node, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('tyre_wave_node:\n  ros__parameters:\n    sidewall:\n      thickness_m: -1.0\n')
    proc = start_node('--params-file', str(bad))
    rc = proc.proc.wait(30)
    out = proc.output()
    assert rc == 2, out
    assert 'Traceback' not in out
    assert "'sidewall.thickness_m'" in out and '[0.0001, 0.1] m' in out
