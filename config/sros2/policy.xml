<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access-control policy for the glider graph (README, "Who may steer the estimate").
  Only the GPS driver enclave may publish gps/fix, only the post-dive node may publish
  prior_profile and prior_handover; the estimator may read them but not write them; only
  the estimator may publish datum, the map origin the post-dive node lays its path in
  (test_packaging checks each node's lists against the nodes' own). Generate the enclaves'
  permissions from it:
    ros2 security create_keystore keystore
    for e in /glider/gps_driver /glider/estimator /glider/postdive; do
      ros2 security create_enclave keystore $e
      ros2 security create_permission keystore $e config/sros2/policy.xml
    done
  then run each node with ROS_SECURITY_KEYSTORE=keystore ROS_SECURITY_ENABLE=true
  ROS_SECURITY_STRATEGY=Enforce, each with its enclave (ros-args option "enclave",
  e.g. /glider/estimator).
  Topic names are relative to the profile's namespace (ns): set ns to the glider's
  namespace (e.g. /sg171) if the nodes run under one. A real deployment also allows each
  node its parameter services and /rosout (sros2's common/node.xml include), and the
  ADCP, attitude, pressure and TTW drivers their topics in the same way.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/glider/gps_driver">
      <profiles>
        <profile ns="/" node="gps_driver">
          <topics publish="ALLOW">
            <topic>gps/fix</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/glider/postdive">
      <profiles>
        <profile ns="/" node="postdive">
          <topics subscribe="ALLOW">
            <topic>adcp/ensemble</topic>
            <topic>attitude</topic>
            <topic>pressure</topic>
            <topic>ttw_velocity</topic>
            <topic>gps/fix</topic>
            <topic>datum</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>prior_profile</topic>
            <topic>prior_handover</topic>
            <topic>dive/profiles</topic>
            <topic>dive/profiles/table</topic>
            <topic>dive/path</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics publish="DENY">
            <topic>gps/fix</topic>
            <topic>datum</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/glider/estimator">
      <profiles>
        <profile ns="/" node="estimator">
          <topics subscribe="ALLOW">
            <topic>adcp/ensemble</topic>
            <topic>attitude</topic>
            <topic>pressure</topic>
            <topic>ttw_velocity</topic>
            <topic>gps/fix</topic>
            <topic>prior_profile</topic>
            <topic>prior_handover</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>current_profile</topic>
            <topic>current_profile/table</topic>
            <topic>odometry</topic>
            <topic>fix</topic>
            <topic>datum</topic>
            <topic>markers</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics publish="DENY">
            <topic>gps/fix</topic>
            <topic>prior_profile</topic>
            <topic>prior_handover</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
