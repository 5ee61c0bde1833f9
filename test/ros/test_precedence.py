"""The reading of rcl's parameter table in ``ros/precedence.py`` against rclpy itself, and what the node corrects.

``rcl_values`` must predict exactly the overrides rclpy gives a node for a
command line (the node only corrects values where it does); the cases are the
ones where rclpy's result is not the last value given (docs/parameters.md,
"Which block applies").  Each case runs rclpy in a context of its own.
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros

FILES = {
    'wheel': '/y/tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 2.3e5\n',
    'star': '/**:\n  ros__parameters:\n    pressure_pa: 1.7e5\n    cache_size: 8\n',
    'integer': '/**:\n  ros__parameters:\n    pressure_pa: 200000\n',
    'bare': 'tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 1.5e5\n',
    'both': '/y/tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 2.3e5\ntyre_wave_node:\n  ros__parameters:\n'
            '    pressure_pa: 1.5e5\n    cache_size: 4\n',
    'bare_and_star': '/**:\n  ros__parameters:\n    cache_size: 8\ntyre_wave_node:\n  ros__parameters:\n'
                     '    pressure_pa: 1.5e5\n',
}

#: (namespace, ROS arguments with {file} placeholders, what rclpy gives, what the command line means).  rclpy is
#: given what the node gives it: a file whose only block for the node is the bare one goes as a copy keyed '/**'.
CASES = {
    'p_after_file_after_p': ('/y', ['-p', 'cache_size:=2', '--params-file', '{wheel}', '-p', 'pressure_pa:=1.8e5'],
                             {'pressure_pa': 2.3e5, 'cache_size': 2}, {'pressure_pa': 1.8e5, 'cache_size': 2}),
    'string_after_double': ('/y', ['--params-file', '{star}', '-p', 'pressure_pa:=abc'],
                            {'pressure_pa': 1.7e5, 'cache_size': 8}, {'pressure_pa': 'abc', 'cache_size': 8}),
    'array_after_double': ('/y', ['--params-file', '{star}', '-p', 'pressure_pa:=[1.0, 2.0]'],
                           {'pressure_pa': 1.7e5, 'cache_size': 8}, {'pressure_pa': [1.0, 2.0], 'cache_size': 8}),
    'double_after_integer': ('/y', ['--params-file', '{integer}', '--params-file', '{star}'],
                             {'pressure_pa': 200000, 'cache_size': 8}, {'pressure_pa': 1.7e5, 'cache_size': 8}),
    'star_reappearing': ('/y', ['--params-file', '{star}', '--params-file', '{wheel}', '--params-file', '{star}'],
                         {'pressure_pa': 2.3e5, 'cache_size': 8}, {'pressure_pa': 1.7e5, 'cache_size': 8}),
    'bare_in_a_namespace': ('/y', ['--params-file', '{both}'],
                            {'pressure_pa': 1.5e5, 'cache_size': 4}, {'pressure_pa': 2.3e5, 'cache_size': 4}),
    'bare_elsewhere': ('/z', ['--params-file', '{bare}', '-p', 'cache_size:=3'],
                       {'pressure_pa': 1.5e5, 'cache_size': 3}, {'pressure_pa': 1.5e5, 'cache_size': 3}),
    'bare_not_copied_in_a_namespace': ('/z', ['--params-file', '{bare_and_star}'],
                                       {'cache_size': 8}, {'pressure_pa': 1.5e5, 'cache_size': 8}),
    'root_p_after_bare': ('', ['--params-file', '{bare_and_star}', '-p', 'pressure_pa:=1.9e5'],
                          {'pressure_pa': 1.5e5, 'cache_size': 8}, {'pressure_pa': 1.9e5, 'cache_size': 8}),
}


def _rclpy_overrides(argv: list[str], namespace: str) -> dict:
    """Return the overrides rclpy gives a ``tyre_wave_node`` in ``namespace`` for ``argv`` (a context of its own)."""
    import rclpy
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(args=argv, context=context)
    try:
        node = Node('tyre_wave_node', namespace=namespace or None, context=context, start_parameter_services=False,
                    enable_rosout=False)
        try:
            return {name: p.value for name, p in node._parameter_overrides.items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('case', sorted(CASES))
def test_rcl_values_predict_rclpy_and_intended_values_are_the_last_given(ros_domain_id, tmp_path, case):
    from tyre_wave_ros.ros.params_file import prepare_command_line
    from tyre_wave_ros.ros.precedence import intended_values, rcl_values

    paths = {}
    for name, text in FILES.items():
        paths[name] = tmp_path / f'{name}.yaml'
        paths[name].write_text(text)
    namespace, args, by_rclpy, meant = CASES[case]
    args = [a.format(**{k: str(v) for k, v in paths.items()}) for a in args]
    argv = ['tyre_wave_node', '--ros-args', *args] + (['-r', f'__ns:={namespace}'] if namespace else [])
    copies = tmp_path / 'copies'
    copies.mkdir()
    command_line = prepare_command_line(argv, str(copies))
    fqn = f'{namespace}/tyre_wave_node'
    actual = _rclpy_overrides(command_line.argv, namespace)
    assert actual == by_rclpy                                         # rclpy, as this test states it
    predicted = rcl_values(command_line.assignments, fqn)
    assert {name: a.value for name, a in predicted.items()} == actual   # the module's reading of rcl
    intended = intended_values(command_line.assignments, fqn, 'tyre_wave_node')
    assert {name: a.value for name, a in intended.items()} == meant
