"""runtime.probe.GraphInputs over real DDS, in this process: what a graph reads (its nodes' input
statuses on /diagnostics), which of those topics it publishes itself (the DDS graph), and when
its inputs have matched a replay's publishers (the ``publishers`` their statuses report)."""

from __future__ import annotations

import time


def test_graph_inputs_names_readers_and_the_graphs_own_publishers() -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from surround_reid_msgs.msg import TrackletArray
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.probe import GraphInputs
    from surround_reid_ros.ros.runtime.session import ros_context, spinning
    from surround_reid_ros.ros.topics import DIAGNOSTICS_TOPIC

    own, fed = "/surround_reid/front/tracklets", "/surround_reid/left/tracklets"
    with ros_context():
        # a graph of two nodes: a "tracker" that reads its images and publishes `own`, and a
        # "fusion" that reads `own` and `fed`; `fed` is published by a node outside the graph
        tracker = rclpy.create_node("tracker_front", namespace="/surround_reid")
        fusion = rclpy.create_node("fusion", namespace="/surround_reid")
        outsider = rclpy.create_node("bag_player")
        probe = rclpy.create_node("probe")
        nodes = (tracker, fusion, outsider, probe)
        try:
            tracker.create_publisher(TrackletArray, own, reliable_qos())
            outsider.create_publisher(TrackletArray, fed, reliable_qos())
            reads = {tracker: ["/camera/front/image_raw/compressed"], fusion: [own, fed]}
            diagnostics = {n: n.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, reliable_qos()) for n in reads}
            inputs = GraphInputs(probe, ["/surround_reid/tracker_front", "/surround_reid/fusion"])
            assert not inputs.complete()
            assert inputs.missing() == ["/surround_reid/fusion", "/surround_reid/tracker_front"]
            matched = {own: 1, fed: 1}  # what each input reports it has matched

            def report() -> None:
                for node, topics in reads.items():
                    name = node.get_fully_qualified_name()
                    diagnostics[node].publish(DiagnosticArray(status=[
                        DiagnosticStatus(name=f"{name}: input {t}",
                                         values=[KeyValue(key="publishers", value=str(matched.get(t, 0)))])
                        for t in topics
                    ] + [DiagnosticStatus(name=f"{name}: process")]))

            with spinning(probe, 0.02):
                deadline = time.monotonic() + 20.0
                while not inputs.complete():
                    assert time.monotonic() < deadline, f"no report from {inputs.missing()}"
                    report()
                    time.sleep(0.1)
                topics = ["/camera/front/image_raw/compressed", own, fed, "/ground_truth/front"]
                assert inputs.readers(topics) == {topics[0]: 1, own: 1, fed: 1, topics[3]: 0}
                # the outsider's publisher on `fed` is no echo of the graph's: a bag's copy of it is replayed
                assert inputs.writers(topics) == {own: ["/surround_reid/tracker_front"]}
                # a replay of the image: the tracker's input must report one more publisher, after the start
                time.sleep(0.2)  # the reports above are all in
                before, since = inputs.publishers(topics[:1]), time.monotonic()
                assert before == {("/surround_reid/tracker_front", topics[0]): 0}
                report()  # a report that still says 0
                assert inputs.wait_for_publishers(before, since, timeout_s=0.5) == [
                    f"/surround_reid/tracker_front: {topics[0]}"]
                matched[topics[0]] = 1
                report()
                assert inputs.wait_for_publishers(before, since, timeout_s=10.0) == []
        finally:
            for node in nodes:
                node.destroy_node()
