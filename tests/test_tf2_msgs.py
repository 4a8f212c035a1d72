"""tf2_msgs, built by `make` from interfaces/tf2_msgs where no ROS install provides it, is the
real Jazzy TFMessage: the same type hash, and rclpy publishes and receives it."""

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from walker_ros import contract

# Jazzy's tf2_msgs/msg/TFMessage (RIHS01: the hash of its type description, fields included).
JAZZY_TYPE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_type_hash_is_jazzy_tf2_msgs(ros):
    node = ros.add(Node, "tf_hash")
    node.create_publisher(TFMessage, contract.TF, contract.STEP_QOS)
    (info,) = node.get_publishers_info_by_topic(contract.TF)
    assert info.topic_type == "tf2_msgs/msg/TFMessage"
    assert str(info.topic_type_hash) == JAZZY_TYPE_HASH


def test_rclpy_publishes_and_receives_it(ros):
    talker, listener = ros.add(Node, "tf_talker"), ros.add(Node, "tf_listener")
    got = []
    listener.create_subscription(TFMessage, contract.TF, got.append, contract.STEP_QOS)
    pub = talker.create_publisher(TFMessage, contract.TF, contract.STEP_QOS)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    sent = TFMessage(transforms=[TransformStamped(child_frame_id=contract.HULL_FRAME)])
    sent.transforms[0].header.frame_id = contract.WORLD_FRAME
    sent.transforms[0].transform.translation.x = 1.5
    pub.publish(sent)
    assert ros.spin_until(lambda: got)
    assert got == [sent]
