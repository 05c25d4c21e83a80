<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 permissions for who may move the shaker: the operator's enclave alone requests the exciter's start,
     abort and lifecycle services and sets its parameters; the exciter's enclave alone replies on them. The
     operator's console (its web page, pantomon_ros console) runs in the operator's enclave: whoever may use its
     page acts as the operator (it binds to 127.0.0.1 unless allow_remote, then with a token). Sign it per enclave:
       ros2 security create_permission ~/pantomon_keystore /pantomon/exciter  sros2_policy.xml
       ros2 security create_permission ~/pantomon_keystore /pantomon/operator sros2_policy.xml
     The other nodes' enclaves take a policy generated from the running graph (ros2 security generate_policy),
     with these services removed from it. -->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/pantomon/exciter">
      <profiles>
        <profile ns="/" node="exciter">
          <services reply="ALLOW">
            <service>exciter/start</service>
            <service>exciter/abort</service>
            <service>exciter/change_state</service>
            <service>exciter/get_state</service>
            <service>exciter/get_available_states</service>
            <service>exciter/get_available_transitions</service>
            <service>exciter/get_transition_graph</service>
            <service>exciter/get_parameters</service>
            <service>exciter/set_parameters</service>
            <service>exciter/set_parameters_atomically</service>
            <service>exciter/describe_parameters</service>
            <service>exciter/get_parameter_types</service>
            <service>exciter/list_parameters</service>
          </services>
          <topics publish="ALLOW">
            <topic>shaker_controller/commands</topic>
            <topic>pantomon/test_events</topic>
            <topic>diagnostics</topic>
            <topic>exciter/transition_event</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>pantograph/accel/frame</topic>
            <topic>pantograph/accel/head</topic>
            <topic>pantograph/accel/frame/batch</topic>
            <topic>pantograph/accel/head/batch</topic>
            <topic>clock</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pantomon/operator">
      <profiles>
        <profile ns="/" node="pantomon_operator">
          <services request="ALLOW">
            <service>exciter/start</service>
            <service>exciter/abort</service>
            <service>exciter/change_state</service>
            <service>exciter/get_state</service>
            <service>exciter/get_parameters</service>
            <service>exciter/set_parameters</service>
          </services>
          <topics subscribe="ALLOW">
            <topic>pantomon/test_events</topic>
            <topic>pantomon/verdict</topic>
            <topic>pantomon/phase</topic>
            <topic>diagnostics</topic>
          </topics>
        </profile>
        <profile ns="/" node="console">
          <services request="ALLOW">
            <service>exciter/start</service>
            <service>exciter/abort</service>
            <service>exciter/change_state</service>
            <service>exciter/get_state</service>
            <service>exciter/get_parameters</service>
            <service>exciter/set_parameters</service>
          </services>
          <services reply="ALLOW">
            <service>console/describe_parameters</service>
            <service>console/get_parameter_types</service>
            <service>console/get_parameters</service>
            <service>console/list_parameters</service>
            <service>console/set_parameters</service>
            <service>console/set_parameters_atomically</service>
          </services>
          <topics subscribe="ALLOW">
            <topic>pantomon/test_events</topic>
            <topic>pantomon/verdict</topic>
            <topic>pantomon/phase</topic>
            <topic>diagnostics</topic>
            <topic>exciter/transition_event</topic>
            <topic>parameter_events</topic>
            <topic>rosout</topic>
            <topic>clock</topic>
            <topic>pantograph/accel/frame</topic>
            <topic>pantograph/accel/head</topic>
            <topic>pantograph/accel/frame/batch</topic>
            <topic>pantograph/accel/head/batch</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>diagnostics</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
