# foxglove_msgs/msg/ImageAnnotations
# Array of annotations for a 2D image (the definition foxglove_msgs' ROS 2 packages shipped before
# uuid, lineage and metadata fields were added)

foxglove_msgs/CircleAnnotation[] circles
foxglove_msgs/PointsAnnotation[] points
foxglove_msgs/TextAnnotation[] texts
