"""Names vulture reports as unused that are public API the package itself does not call.

Read by vulture only (``[tool.vulture]`` in pyproject.toml), never imported or run: each line
names one attribute (``_.name``), with the reason it stays. Anything else vulture reports is
dead code: delete it rather than list it here.
"""

# ruff: noqa: B018, F821

# quadmanip/__init__.py: the lazy top-level names (PEP 562 module hooks, called by Python).
_.__getattr__
_.__dir__

# Methods and properties of classes exported at the top level (quadmanip.__all__) or
# documented in the README, for users of the library.
_.as_dict  # StepLog.as_dict: a step's logged values by signal name
_.from_urdf  # QuadManipModel.from_urdf: build the model from another URDF file
_.base_rotation  # QuadManipModel.base_rotation: R of the base at q
_.arm_com_offset  # QuadManipModel.arm_com_offset: ζc, shown in notebooks/00_model_tour
_.frame_position_world  # QuadManipModel.frame_position_world: a frame's position, world
_.frame_position_base  # QuadManipModel.frame_position_base: used in notebooks 00 and 01
_.arm_inertia  # QuadManipModel.arm_inertia: CRBA's arm block
_.hover_rotor_speed_sq  # QuadManipModel.hover_rotor_speed_sq: rotor speed² at hover
_.end_effector_frame_id  # QuadManipModel.end_effector_frame_id: Pinocchio frame index
_.base_frame_id  # QuadManipModel.base_frame_id: Pinocchio frame index
_.with_load_mass  # VehicleParams.with_load_mass: the parameters with another load
_.derivative  # Plant.derivative: (v, a) at a state
_.energy  # Plant.energy: kinetic + potential energy
_.momentum_world  # Plant.momentum_world: linear and angular momentum, world frame
_.any_saturated  # MixerOutput.any_saturated: whether a rotor hit its speed bound
_.arm_target_rad  # SimulationResult.arm_target_rad: the arm targets at the sample times
_.to_external_force  # Disturbance.to_external_force: the ExternalForce a push applies
_.literature  # Aerodynamics.literature(): the literature's coefficients, README
_.active_disturbances  # Scenario.active_disturbances: pushes acting at t
_.rotor_thrust_factors_at  # Scenario.rotor_thrust_factors_at: rotor faults at t
_.to_toml  # Scenario.to_toml: write a scenario file (the inverse of load_scenario)
_.read_csv  # SweepTable.read_csv: a sweep table written by to_csv
_.to_pandas  # SweepTable.to_pandas: the table as a DataFrame (pandas optional)
_.lambda_array  # AttitudeGains.lambda_array: λ as a read-only array
_.rho_array  # AttitudeGains.rho_array: ρ as a read-only array
_.inner_limit_array  # AttitudeGains.inner_limit_array: M_i1 as a read-only array
_.total_force_world_N  # ContactState.total_force_world_N: the ground's total force
_.ground_force_world_N  # MujocoPlant.ground_force_world_N (MujocoPlant: README)
_.write_mjcf  # MujocoPlant.write_mjcf: the MJCF export, README code block
_.kinetic_energy  # MujocoPlant.kinetic_energy: for energy cross-checks
_.center_of_mass_world  # MujocoPlant.center_of_mass_world: for cross-checks
_.frames_shown  # LiveViewer.frames_shown: documented counter of acknowledged samples

# Fields of public result dataclasses, read by users (the package only writes them).
_.error_quat_wxyz  # AttitudeOutput.error_quat_wxyz
_.com_offset_hat_m  # FlightCommand.com_offset_hat_m
_.rotor_thrust_N  # RelaxedHover (controllers.fault_tolerant): the equilibrium's numbers
_.roll_pitch_rate_rad_s  # RelaxedHover
_.cone_deg  # RelaxedHover
_.yaw_damping_N_m_s_per_rad  # RelaxedHover
_.rotor_fraction  # RelaxedHover
_.certified  # Variant.certified: whether the variant's gains are certified
_.accel_world_m_s2  # Reference.accel_world_m_s2: for tracking controllers users write
_.yaw_rate_rad_s  # Reference.yaw_rate_rad_s: for tracking controllers users write
_.accel_cmd_m_s2  # SimulationResult series (results.SERIES), filled by name
_.attitude_inner_saturated  # SimulationResult series, filled by name
_.attitude_outer_saturated  # SimulationResult series, filled by name
_.position_saturated  # SimulationResult series, filled by name
_.arm_torque_saturated  # SimulationResult series, filled by name
_.doc  # SeriesSpec.doc: meaning, frame and unit of a recorded series
_.clip_time_s  # ResampledSeries.clip_time_s: the animation clip's times
_.partial_runs  # compare(): the finished runs on the exception, README
_.partial_table  # sweep(): the finished rows on the exception, README
_.penetration_m  # ContactState (GroundContact.state): read by users and the tests
_.normal_speed_m_s  # ContactState
_.contact_world_m  # ContactState

# Attributes of objects of other libraries that the package sets (they read them).
_.writeable  # numpy: ndarray.flags.writeable = False (read-only gain arrays)
_.limited  # MuJoCo spec: joint limits off (mujoco_plant)
_.armature  # MuJoCo spec
_.frictionloss  # MuJoCo spec
_.disableflags  # MuJoCo spec option
_.contype  # MuJoCo spec geom
_.conaffinity  # MuJoCo spec geom
_.condim  # MuJoCo spec geom
_.friction  # MuJoCo spec geom
_.timestep  # MuJoCo model option
_.fullinertia  # MuJoCo spec body

# RecordingWindow stands in for meshcat's ViewerWindow: meshcat.Visualizer calls these.
_.server_proc  # ViewerWindow's attribute (always None here, documented), for callers of meshcat
_.send  # meshcat.Visualizer sends every command through it
_.get_scene  # meshcat.Visualizer.static_html() calls it

# quadmanip.learning: the training record's fields, read by the callers of train().
_.mean_return  # IterationRecord.mean_return: mean of the iteration's 2 N returns
_.max_return  # IterationRecord.max_return: best of them
_.stopped_early  # TrainResult.stopped_early: whether the callback stopped training

# quadmanip.envs: Gymnasium's API, called by Gymnasium and by users.
_.write_episode_html  # QuadManipEnv.write_episode_html: the last episode as animation.html
_._np_random  # gymnasium.vector.VectorEnv's generator, read by its np_random property
_._np_random_seed  # gymnasium.vector.VectorEnv's seed, read by its np_random_seed property
_.close_extras  # gymnasium.vector.VectorEnv.close() calls it

# quadmanip.interfaces: protocol parameters the loop passes by position, and the result's
# signal declarations read by users and tests/test_batch_controller.py.
_.state_out  # BatchController.initial_state's output rows
_.signal_declaration  # SimulationResult.signal_declaration(name)
