"""QoS of the nodes' topics: the profiles, the checks of ``qos_overrides.*`` and the QoS event callbacks.

The spectrum topics (and the estimator's topics) are reliable, volatile,
keep-last ``qos_depth``, the service keep-last ``service_queue_depth``; ``tyre_wave_node`` lets
``qos_overrides.<topic>.<publisher|subscription>.<policy>`` change the
policies of :data:`QOS_OVERRIDE_POLICIES` per endpoint.  rclpy applies an
override without looking at its value, so :func:`check_qos_overrides` refuses
a bad one first, with a message naming where it came from and what is allowed,
and :func:`check_qos_profile` checks the profile rclpy built.  The event
callbacks keep rclpy's incompatible-QoS warnings but nothing else: each event
handler is a waitable the executor checks on every wake-up.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
    qos_policy_name_from_kind,
)
from rclpy.qos_overriding_options import QoSOverridingOptions

from ..model.parameters import ParameterError
from .params_file import value_text

__all__ = ['NO_PUBLISHER_EVENTS', 'NO_SUBSCRIPTION_EVENTS', 'QOS_CHOICES', 'QOS_OVERRIDE_POLICIES',
           'check_qos_overrides', 'check_qos_profile', 'estimator_qos', 'override_hint', 'publisher_events',
           'qos_options', 'qos_text', 'service_qos', 'spectrum_qos', 'subscription_events']

#: Policies of the spectrum topics that ``qos_overrides.<topic>.<publisher|subscription>.<policy>`` may set.
QOS_OVERRIDE_POLICIES = (QoSPolicyKind.RELIABILITY, QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH,
                         QoSPolicyKind.DURABILITY)
#: The values each overridable string policy may take.
QOS_CHOICES = {'reliability': ('reliable', 'best_effort', 'system_default'),
               'history': ('keep_last', 'keep_all', 'system_default'),
               'durability': ('volatile', 'transient_local', 'system_default')}
#: No event handlers at all (the /diagnostics endpoints).
NO_SUBSCRIPTION_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)
NO_PUBLISHER_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)


def spectrum_qos(depth: int) -> QoSProfile:
    """Return the QoS of the spectrum topics: reliable, volatile, keep the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def service_qos(depth: int) -> QoSProfile:
    """Return the QoS of ``get_dynamic_stiffness``: reliable, volatile, the last ``depth`` requests (and answers).

    rclpy's default for services keeps 10, fewer than the requests of 20 clients calling at once: the
    eleventh waiting request pushed the oldest out of the queue, never answered and never seen by the node.
    """
    return spectrum_qos(depth)


def estimator_qos(depth: int) -> QoSProfile:
    """Return the QoS of the estimator's topics: the profile of the spectrum topics (:func:`spectrum_qos`)."""
    return spectrum_qos(depth)


def qos_text(qos: QoSProfile) -> str:
    """Return e.g. ``reliable, volatile, keep_last 1000`` for the start-up line."""
    history = qos.history.name.lower() + (f' {qos.depth}' if qos.history == HistoryPolicy.KEEP_LAST else '')
    return f'{qos.reliability.name.lower()}, {qos.durability.name.lower()}, {history}'


def check_qos_profile(qos: QoSProfile) -> SetParametersResult:
    """Validate a spectrum endpoint's QoS after rclpy applied the overrides (QoSOverridingOptions callback)."""
    if qos.history == HistoryPolicy.KEEP_LAST and not 1 <= qos.depth <= 100_000:
        return SetParametersResult(successful=False, reason=f'depth {qos.depth} is not in [1, 100000]')
    return SetParametersResult(successful=True)


def qos_options() -> QoSOverridingOptions:
    """Return the overriding options of a spectrum endpoint: :data:`QOS_OVERRIDE_POLICIES`, checked."""
    return QoSOverridingOptions(QOS_OVERRIDE_POLICIES, callback=check_qos_profile)


def check_qos_overrides(overrides: dict[str, Parameter], endpoints: dict[str, str],
                        source: Callable[[str], str]) -> None:
    """Check the values of the spectrum endpoints' QoS overrides before rclpy applies them.

    ``endpoints`` maps each resolved topic name to ``'publisher'`` or
    ``'subscription'``; an override of another endpoint, or of a policy not
    overridable, is left for the check of unknown parameters.  ``source(name)``
    says where an override came from (params file or command line).

    Raises
    ------
    ParameterError
        A value of the wrong type or out of range, naming its source and what is allowed.
    """
    for name, override in overrides.items():
        parts = name.rsplit('.', 2)
        if not name.startswith('qos_overrides.') or len(parts) != 3:
            continue
        topic, entity, policy = parts[0][len('qos_overrides.'):], parts[1], parts[2]
        if endpoints.get(topic) != entity:
            continue        # not one of ours: refused as unknown after the endpoints exist
        value = override.value
        if policy == 'depth':
            ok = isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 100_000
            allowed = 'an integer in [1, 100000]'
        elif policy in QOS_CHOICES:
            ok = isinstance(value, str) and value.lower() in QOS_CHOICES[policy]
            allowed = 'one of ' + ', '.join(QOS_CHOICES[policy])
        else:
            continue        # refused as unknown
        if not ok:
            raise ParameterError(f'{source(name)}: parameter {name!r}: value {value_text(value)} is not '
                                 f'allowed; expected {allowed}')


def override_hint(endpoints: Iterable[tuple[str, str]]) -> str:
    """Return the hint of an unknown ``qos_overrides.*`` parameter: the overrides that exist, for ``(topic, kind)``."""
    return '; QoS overrides exist for ' + ', '.join(sorted(
        f'qos_overrides.{topic}.{kind}.<{"|".join(p.name.lower() for p in QOS_OVERRIDE_POLICIES)}>'
        for topic, kind in endpoints))


def subscription_events(node: Node, topic: str, message_lost: Any = None) -> SubscriptionEventCallbacks:
    """Event callbacks of an input topic: rclpy's incompatible-QoS warning (and ``message_lost``) only."""
    def incompatible(event: Any) -> None:
        node.get_logger().warning(
            f"New publisher discovered on topic '{node.resolve_topic_name(topic)}', offering incompatible QoS. No "
            f'messages will be received from it. Last incompatible policy: '
            f'{qos_policy_name_from_kind(event.last_policy_kind)}')
    return SubscriptionEventCallbacks(incompatible_qos=incompatible, message_lost=message_lost,
                                      use_default_callbacks=False)


def publisher_events(node: Node, topic: str) -> PublisherEventCallbacks:
    """Event callbacks of an output topic: rclpy's incompatible-QoS warning only."""
    def incompatible(event: Any) -> None:
        node.get_logger().warning(
            f"New subscription discovered on topic '{node.resolve_topic_name(topic)}', requesting incompatible "
            f'QoS. No messages will be sent to it. Last incompatible policy: '
            f'{qos_policy_name_from_kind(event.last_policy_kind)}')
    return PublisherEventCallbacks(incompatible_qos=incompatible, use_default_callbacks=False)
