# L04 robot description: the ONE source of truth for geometry, joint names and order,
# limits, default stance, PD gains and the masses/inertias the simulator uses.
# Every node, the MJCF generator (`l04 gen-model` -> models/l04.xml) and the tools read it;
# no other file may define these numbers. Validate with `l04 check-params`.
#
# [A] = ASSUMPTION. L04's true numbers are not public: values marked [A] are plausible
# choices for a ~31 kg biped with ~0.7 m legs, to be replaced by the real robot's.
# Unmarked values come from the paper (Sections 2-4).
#
# Units follow the joint type: revolute -> rad, rad/s, N·m, kp N·m/rad, kd N·m·s/rad,
# armature kg·m²; prismatic -> m, m/s, N, kp N/m, kd N·s/m, armature kg.
# Frames: joint angles are right-handed about FLU axes (x forward, y left, z up);
# the paper's foot frame (X forward, Y left, Z down, origin at the COM) is used by the
# gait (params/gait.yaml) and the policy action. See crates/l04_math/src/kinematics.rs.
#
# Joint count. The paper counts 17 joints: head 2, arms 6 (3 per arm), hips 5, legs 4
# (2 linear rods per leg). The 16 canonical joints below are the independently actuated
# ones: head 2 + arms 6 + hips 4 (hip_yaw, hip_roll, hip_pitch_l, hip_pitch_r; "four motors
# in the hip region") + rods 4. The hip_yaw and hip_roll split pairs are one motor each but
# two MJCF joints each (`split_pair`), coupled by an equality constraint: the paper's fifth
# hip joint is the second member of a split pair counted on its own. The MJCF model adds
# one passive slide per leg (`leg_l`, `leg_r`) that carries the virtual foot point F.
/**:
  ros__parameters:
    robot:
      name: l04
      geometry:
        com_to_o_m: 0.17          # paper: COM 0.17 m directly above O
        hip_a_m: 0.065            # [A] a: O -> A, lateral
        hip_b_m: 0.085            # [A] b: A -> C, vertical
        hip_c_m: 0.035            # [A] c: A -> C, lateral
        rod_spacing_m: 0.10       # [A] d: front/back rod spacing along the leg's x
        virtual_leg_min_m: 0.42   # [A] virtual-leg length range l = (l_front + l_back)/2
        virtual_leg_max_m: 0.66   # [A]
        rod_tip_radius_m: 0.02    # [A] spherical rod tips are the contact geoms
      upper_body:                 # [A] attachment points from the body point B (FLU, m)
        neck_m: [0.0, 0.0, 0.32]
        head_offset_m: [0.0, 0.0, 0.10]
        shoulder_m: [0.0, 0.17, 0.24]   # mirrored for the right arm
        upper_arm_length_m: 0.22
        forearm_length_m: 0.22
      joint_order: [hip_yaw, hip_roll, hip_pitch_l, hip_pitch_r,
                    rod_front_l, rod_back_l, rod_front_r, rod_back_r,
                    head_yaw, head_pitch,
                    shoulder_pitch_l, shoulder_roll_l, elbow_l,
                    shoulder_pitch_r, shoulder_roll_r, elbow_r]
      joints:                     # [A] all limits, gains, armature and damping
        hip_yaw:     {type: revolute, position_min: -0.40, position_max: 0.40, velocity_max: 8.0, effort_max: 60.0, kp: 120.0, kd: 3.0, default: 0.0, armature: 0.02, damping: 0.3, split_pair: [hip_yaw_l, hip_yaw_r]}
        hip_roll:    {type: revolute, position_min: -0.30, position_max: 0.30, velocity_max: 8.0, effort_max: 150.0, kp: 400.0, kd: 8.0, default: 0.0, armature: 0.03, damping: 0.3, split_pair: [hip_roll_l, hip_roll_r]}
        hip_pitch_l: {type: revolute, position_min: -0.70, position_max: 0.70, velocity_max: 10.0, effort_max: 90.0, kp: 400.0, kd: 10.0, default: 0.0, armature: 0.02, damping: 0.3}
        hip_pitch_r: {type: revolute, position_min: -0.70, position_max: 0.70, velocity_max: 10.0, effort_max: 90.0, kp: 400.0, kd: 10.0, default: 0.0, armature: 0.02, damping: 0.3}
        rod_front_l: {type: prismatic, position_min: 0.38, position_max: 0.70, velocity_max: 1.5, effort_max: 500.0, kp: 60000.0, kd: 600.0, default: 0.58, armature: 0.3, damping: 5.0}
        rod_back_l:  {type: prismatic, position_min: 0.38, position_max: 0.70, velocity_max: 1.5, effort_max: 500.0, kp: 60000.0, kd: 600.0, default: 0.58, armature: 0.3, damping: 5.0}
        rod_front_r: {type: prismatic, position_min: 0.38, position_max: 0.70, velocity_max: 1.5, effort_max: 500.0, kp: 60000.0, kd: 600.0, default: 0.58, armature: 0.3, damping: 5.0}
        rod_back_r:  {type: prismatic, position_min: 0.38, position_max: 0.70, velocity_max: 1.5, effort_max: 500.0, kp: 60000.0, kd: 600.0, default: 0.58, armature: 0.3, damping: 5.0}
        head_yaw:    {type: revolute, position_min: -1.00, position_max: 1.00, velocity_max: 5.0, effort_max: 10.0, kp: 20.0, kd: 0.5, default: 0.0, armature: 0.005, damping: 0.1}
        head_pitch:  {type: revolute, position_min: -0.50, position_max: 0.50, velocity_max: 5.0, effort_max: 10.0, kp: 20.0, kd: 0.5, default: 0.0, armature: 0.005, damping: 0.1}
        shoulder_pitch_l: {type: revolute, position_min: -2.00, position_max: 2.00, velocity_max: 6.0, effort_max: 30.0, kp: 40.0, kd: 1.0, default: 0.0, armature: 0.01, damping: 0.2}
        shoulder_roll_l:  {type: revolute, position_min: -0.10, position_max: 1.50, velocity_max: 6.0, effort_max: 30.0, kp: 40.0, kd: 1.0, default: 0.10, armature: 0.01, damping: 0.2}
        elbow_l:          {type: revolute, position_min: -2.20, position_max: 0.00, velocity_max: 6.0, effort_max: 20.0, kp: 30.0, kd: 0.8, default: -0.30, armature: 0.01, damping: 0.2}
        shoulder_pitch_r: {type: revolute, position_min: -2.00, position_max: 2.00, velocity_max: 6.0, effort_max: 30.0, kp: 40.0, kd: 1.0, default: 0.0, armature: 0.01, damping: 0.2}
        shoulder_roll_r:  {type: revolute, position_min: -1.50, position_max: 0.10, velocity_max: 6.0, effort_max: 30.0, kp: 40.0, kd: 1.0, default: -0.10, armature: 0.01, damping: 0.2}
        elbow_r:          {type: revolute, position_min: -2.20, position_max: 0.00, velocity_max: 6.0, effort_max: 20.0, kp: 30.0, kd: 0.8, default: -0.30, armature: 0.01, damping: 0.2}
      bodies:                     # [A] one entry per link kind; L/R links mirror com_m's y
        # com_m: centre of mass in the link frame (FLU, m); inertia_kgm2: principal [ixx, iyy, izz]
        torso:         {mass_kg: 13.0, com_m: [0.0, 0.0, 0.12], inertia_kgm2: [0.32, 0.26, 0.14]}
        neck:          {mass_kg: 0.3,  com_m: [0.0, 0.0, 0.03], inertia_kgm2: [0.0004, 0.0004, 0.0003]}
        head:          {mass_kg: 1.7,  com_m: [0.0, 0.0, 0.0],  inertia_kgm2: [0.008, 0.008, 0.007]}
        shoulder:      {mass_kg: 0.4,  com_m: [0.0, 0.03, 0.0], inertia_kgm2: [0.0004, 0.0004, 0.0004]}
        upper_arm:     {mass_kg: 1.2,  com_m: [0.0, 0.0, -0.11], inertia_kgm2: [0.006, 0.006, 0.0008]}
        forearm:       {mass_kg: 0.8,  com_m: [0.0, 0.0, -0.10], inertia_kgm2: [0.004, 0.004, 0.0005]}
        yaw_carrier:   {mass_kg: 0.9,  com_m: [0.0, 0.03, 0.0], inertia_kgm2: [0.0015, 0.0015, 0.0015]}
        roll_link:     {mass_kg: 1.3,  com_m: [0.0, 0.015, -0.04], inertia_kgm2: [0.003, 0.003, 0.002]}
        thigh:         {mass_kg: 2.6,  com_m: [0.0, 0.0, -0.12], inertia_kgm2: [0.02, 0.02, 0.004]}
        rod:           {mass_kg: 0.35, com_m: [0.0, 0.0, -0.25], inertia_kgm2: [0.004, 0.004, 0.0001]}
        virtual_foot:  {mass_kg: 0.02, com_m: [0.0, 0.0, 0.0],  inertia_kgm2: [0.00001, 0.00001, 0.00001]}
      simulation:                 # MuJoCo settings (sim only; the robot build ignores them)
        timestep_s: 0.001
        foot_friction: 1.0        # [A] sliding friction of the rod tips
        # Split pairs and the virtual-foot slide are equality constraints; a 2 ms time
        # constant (2 x timestep) and near-1 impedance keep the pair within 1e-3 rad.
        equality_solref: [0.002, 1.0]
        equality_solimp: [0.99, 0.999, 0.0001, 0.5, 2.0]
