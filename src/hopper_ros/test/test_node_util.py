"""hopper_ros: the conversions round-trip, the QoS profiles are what the topic contract
says, declared parameters refuse out-of-range values by name, status names tell robots
apart, a refused publish is counted, and a loop thread's death ends the process's spin."""

import math

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from hopper_description.parameters import NAMES, default_params
from hopper_msgs.msg import HopEvent
from hopper_ros import node_util
from hopper_ros.node_util import (
    PublishGuard,
    declare,
    hardware_id,
    qos_best_effort,
    qos_events,
    qos_latched,
    qos_stream,
    stamp_to_float,
    status_name,
    time_msg,
)
from hopper_ros.ros_conversions import (
    EVENT_CODES,
    EVENT_KINDS,
    joint_state_msg,
    joint_state_sample,
    params_from_msg,
    params_to_msg,
)


@pytest.fixture(scope="module")
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=231)
    yield ctx
    rclpy.shutdown(context=ctx)


def make_node(context, name, namespace=""):
    return rclpy.create_node(name, namespace=namespace, context=context)


def test_parameters_round_trip_through_their_message():
    for model in ("double", "single"):
        p = default_params(model)
        back = params_from_msg(params_to_msg(p))
        assert back.model == p.model
        assert all(getattr(back, n) == getattr(p, n) for n in NAMES)
        assert back.hash == p.hash


def test_joint_states_in_any_order_and_without_velocities():
    js = joint_state_msg(time_msg(1.5), [0.4, 0.01, 0.002], [0.1, -0.2, 0.3], 12.5)
    order = [2, 0, 1]  # a driver that lists the joints its own way
    js.name = [js.name[i] for i in order]
    js.position = [js.position[i] for i in order]
    js.velocity = [js.velocity[i] for i in order]
    js.effort = [js.effort[i] for i in order]
    pos, vel, u = joint_state_sample(js)
    assert list(pos) == [0.4, 0.01, 0.002] and list(vel) == [0.1, -0.2, 0.3] and u == 12.5
    board = joint_state_msg(time_msg(0.0), [0.4, 0.0, 0.0], [math.nan] * 3, 0.0)
    assert list(board.velocity) == []  # no velocity measured: the JointState convention
    assert all(math.isnan(v) for v in joint_state_sample(board)[1])


def test_event_codes_are_the_message_constants():
    assert EVENT_CODES["apex"] == HopEvent.APEX and EVENT_CODES["touchdown"] == HopEvent.TOUCHDOWN
    assert all(EVENT_KINDS[c] == k for k, c in EVENT_CODES.items())


def test_time_messages_round_trip_to_the_nanosecond():
    for t in (0.0, 1.999999999, 1797912091.893454141, 12.0000000004):
        m = time_msg(t)
        assert 0 <= m.nanosec < 1_000_000_000
        assert abs(stamp_to_float(m) - t) < 1e-6 * max(1.0, abs(t)) * 1e-3


def test_qos_profiles_of_the_topic_contract():
    s = qos_stream()
    assert (s.reliability, s.history, s.depth) == (
        ReliabilityPolicy.RELIABLE,
        HistoryPolicy.KEEP_LAST,
        1000,
    )
    assert qos_best_effort().reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos_events().durability == DurabilityPolicy.TRANSIENT_LOCAL
    latched = qos_latched()
    assert latched.depth == 1 and latched.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_declared_parameters_refuse_out_of_range_and_unknown_choices(context):
    from rclpy.parameter import Parameter

    node = rclpy.create_node(
        "declaring",
        context=context,
        parameter_overrides=[Parameter("gain", value=7.0), Parameter("mode", value="fast")],
    )
    try:
        from rclpy.exceptions import InvalidParameterValueException

        # rclpy refuses it against the descriptor's range, naming the field and the range.
        with pytest.raises(InvalidParameterValueException, match=r"gain out of range Min: 0.0"):
            declare(node, "gain", 1.0, "a gain", (0.0, 5.0))
        with pytest.raises(ValueError, match=r"'mode': value 'fast' is not one of"):
            declare(node, "mode", "slow", "a mode", ["slow", "exact"])
        assert declare(node, "ok", 2, "an integer", (0, 3)) == 2
    finally:
        node.destroy_node()


def test_status_names_and_hardware_ids_carry_the_namespace(context):
    plain, ns = make_node(context, "hopper_sim"), make_node(context, "hopper_sim", "robot1")
    try:
        assert status_name(plain, "simulator") == "hopper_sim: simulator"
        assert status_name(ns, "simulator") == "robot1/hopper_sim: simulator"
        assert hardware_id(plain) == "hopper" and hardware_id(ns, "board") == "robot1/board"
    finally:
        plain.destroy_node()
        ns.destroy_node()


def test_a_refused_publish_is_counted_not_raised():
    from rclpy._rclpy_pybind11 import RCLError

    class Refusing:
        topic_name = "/joint_states"

        def publish(self, msg):
            raise RCLError("Failed to publish: cannot publish data")

    g = PublishGuard()
    assert not g.publish(Refusing(), object())
    g.call(lambda: Refusing().publish(None))
    assert g.failures == 2 and "cannot publish data" in g.last
    assert g.values()["publish_failures"] == 2
    with pytest.raises(TypeError):  # a programming error is not a middleware refusal
        g.call(lambda: None + 1)


def test_a_loop_death_stops_the_spin_after_the_safe_stop(context, monkeypatch):
    from hopper_description.realtime import ThreadDeath

    monkeypatch.setattr(node_util, "_STOP", [])
    monkeypatch.setattr(node_util, "_DEATHS", [])
    node = make_node(context, "dying")
    said = []
    try:
        death = ThreadDeath("control_loop", "RuntimeError: boom", "")
        node_util.loop_died(node, death, lambda: said.append("safe"))
        assert said == ["safe"] and node_util._STOP and node_util._DEATHS[0] is death
    finally:
        node.destroy_node()
