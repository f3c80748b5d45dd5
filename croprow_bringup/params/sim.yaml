# The MuJoCo field simulator with perception and the controller, as 'croprow launch sim' starts them:
#   ros2 launch croprow_bringup sim.launch.py
# Perception and the controller run on the simulator's /clock; the controller starts armed and resumes
# after any outage (the simulator pauses between lockstep frames and resets the robot between trials).
/**/croprow_sim:
  ros__parameters:
    scenario: ""          # empty: croprow_sim/scenarios/default.yaml; a name there or a file
    lockstep: true        # the next frame only after perception and the controller answered

/**/croprow_perception:
  ros__parameters:
    use_sim_time: true

/**/croprow_controller:
  ros__parameters:
    use_sim_time: true
    armed_on_start: true
    rearm_after_s: 0.0

# configures and activates perception, then the controller; Ctrl-C on it deactivates them (the controller's
# zero). node_names and autostart: the launch files set them to the nodes they start
/**/croprow_lifecycle_manager:
  ros__parameters:
    transition_timeout_s: 60.0   # s for each transition's answer (perception's configure loads the network)
    service_timeout_s: 60.0      # s for a node's lifecycle services to appear after its start
