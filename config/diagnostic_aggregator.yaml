# Analyzers for diagnostic_aggregator's aggregator_node (node name `analyzers`), so that rqt_robot_monitor
# shows the validator's statuses grouped under "Validation":
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file \
#       $(ros2 pkg prefix --share mapval_ros)/config/diagnostic_aggregator.yaml
# The node's statuses are named "<node name>: <task>" (diagnostic_updater's convention): `startswith` takes
# every status of the node; with another node name (-r __node:=NAME) replace mapval_validator below.
# `expected` names the two statuses, so the group says which is missing while the node is not running.
# The prefix is removed in the display: /Validation/road validation, /Validation/inputs. Lists, not single
# strings: the ROS 2 aggregator reads these parameters as string arrays.
analyzers:
  ros__parameters:
    validation:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Validation
      startswith: ["mapval_validator:"]
      expected: ["mapval_validator: road validation", "mapval_validator: inputs"]
      remove_prefix: ["mapval_validator"]
      timeout: 5.0
