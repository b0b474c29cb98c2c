"""What one DDS message between two processes costs here: the profile behind ``bench dds``.

Two processes (``role:=ping`` and ``role:=pong``) bounce one EncoderReading back and forth ``count``
times over the control loop's lockstep QoS (reliable, keep last 50), each with its own wait set and
pre-serialized (raw) messages, so that almost nothing but rcl, rmw and Fast DDS is measured. Each
writes its round-trip time and its CPU time (user, system) and context switches per round trip to
``result_path`` (JSON). ``in_process`` measures the same publish + take inside one process (no
other process, no wake-up), the Python-side floor.
"""
from __future__ import annotations

import json
import resource
import sys
import time

from .launcher import teardown_limit

#: QoS of the lockstep control loop (sim_bridge.topics.control_qos('lockstep')).
PING, PONG = '/oddchain_bench/ping', '/oddchain_bench/pong'


def _usage():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime, r.ru_stime, r.ru_nvcsw, r.ru_nivcsw


def _link(node, out_topic: str, in_topic: str, timeout: float):
    """A publisher on out_topic and a raw subscription to in_topic (lockstep QoS), matched both ways
    (or timeout s), and the serialized message to send."""
    from rclpy.serialization import serialize_message

    from oddchain_msgs.msg import EncoderReading
    from sim_bridge.topics import control_qos
    qos = control_qos('lockstep')
    pub = node.create_publisher(EncoderReading, out_topic, qos)
    sub = node.create_subscription(EncoderReading, in_topic, lambda _m: None, qos, raw=True)
    deadline = time.monotonic() + timeout
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and time.monotonic() < deadline:
        time.sleep(0.01)
    return pub, sub, serialize_message(EncoderReading())


def in_process(count: int = 5000) -> float:
    """Microseconds for publish + take of one raw EncoderReading within one process."""
    import rclpy

    from oddchain_msgs.msg import EncoderReading
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['--ros-args', '--disable-rosout-logs'])
    try:
        node = rclpy.create_node('oddchain_bench_inproc', context=ctx, start_parameter_services=False)
        pub, sub, raw = _link(node, '/oddchain_bench/inproc', '/oddchain_bench/inproc', 5.0)
        take = sub.handle.take_message
        t0 = time.perf_counter()
        for _ in range(count):
            pub.publish(raw)
            take(EncoderReading, True)
        return (time.perf_counter() - t0) / count * 1e6
    finally:
        with teardown_limit():
            rclpy.try_shutdown(context=ctx)


def main(args=None) -> None:
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from oddchain_msgs.msg import EncoderReading
    rclpy.init(args=args)
    node = rclpy.create_node('oddchain_pingpong')
    role = node.declare_parameter('role', 'ping').value
    count = int(node.declare_parameter('count', 3000).value)
    result_path = node.declare_parameter('result_path', '').value
    out_topic, in_topic = (PING, PONG) if role == 'ping' else (PONG, PING)
    pub, sub, raw = _link(node, out_topic, in_topic, 30.0)
    time.sleep(0.5)                                   # both sides matched both ways
    ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
    take = sub.handle.take_message

    def receive() -> bool:
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            ws.clear_entities()
            ws.add_subscription(sub.handle)
            ws.wait(100_000_000)
            if take(EncoderReading, True) is not None:
                return True
        return False

    done = 0
    u0 = _usage()
    t0 = time.perf_counter()
    for _ in range(count):
        if role == 'ping':
            pub.publish(raw)
            if not receive():
                break
        else:
            if not receive():
                break
            pub.publish(raw)
        done += 1
    wall = time.perf_counter() - t0
    u1 = _usage()
    k = max(done, 1)
    res = {'role': role, 'round_trips': done, 'round_trip_us': wall / k * 1e6,
           'user_us_per_round_trip': (u1[0] - u0[0]) / k * 1e6, 'sys_us_per_round_trip': (u1[1] - u0[1]) / k * 1e6,
           'voluntary_switches_per_round_trip': (u1[2] - u0[2]) / k,
           'involuntary_switches_per_round_trip': (u1[3] - u0[3]) / k}
    time.sleep(0.3)                                   # the other side's last message
    if result_path:
        with open(result_path, 'w') as fh:
            json.dump(res, fh)
    from .take_loop import shut_down_rclpy
    shut_down_rclpy(node)
    sys.exit(0 if done == count else 1)


if __name__ == '__main__':
    main()
