// the playroom MJCF (docs/design.md §2), embedded so the library needs no files at run time.
// frame: x right, y away from the robot, z up; the desk top is z = 0. sizes in metres.
// geometry is deliberately generous (wide handles, 10x5x5 cm block, open-top shelf) so that
// scripted skills and learned policies succeed reliably.
#include "sim/env.h"

namespace mcil::sim {

const std::string& playroom_xml() {
  static const std::string xml = R"MJCF(
<mujoco model="playroom">
  <compiler autolimits="true" angle="radian"/>
  <option timestep="0.0033333333333" gravity="0 0 -9.81" impratio="4" cone="elliptic"/>
  <visual>
    <global offwidth="256" offheight="256"/>
    <quality offsamples="0" shadowsize="1024"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <default>
    <geom friction="1 0.005 0.0001"/>
    <default class="fixedpart"><geom rgba="0.62 0.48 0.33 1"/></default>
    <default class="visual"><geom contype="0" conaffinity="0" group="1"/></default>
  </default>
  <worldbody>
    <light pos="0 -0.3 1.5" dir="0 0.2 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="2 2 0.1" rgba="0.3 0.3 0.32 1"/>
    <camera name="fixed" mode="fixed" pos="0 -0.78 0.68" xyaxes="1 0 0 0 0.707 0.707" fovy="60"/>

    <!-- desk: top x [-0.55,0.55], y [-0.25,0.35], z [-0.03,0]; low rims keep the block on it. -->
    <body name="desk">
      <geom name="desk_top" class="fixedpart" type="box" pos="0 0.05 -0.015" size="0.55 0.30 0.015"/>
      <geom name="rim_left" class="fixedpart" type="box" pos="-0.56 0.05 0.0075" size="0.01 0.30 0.0225"/>
      <geom name="rim_right" class="fixedpart" type="box" pos="0.56 0.05 0.0075" size="0.01 0.30 0.0225"/>
      <geom name="rim_back" class="fixedpart" type="box" pos="0 0.36 0.0075" size="0.57 0.01 0.0225"/>
      <geom name="leg_l" class="visual" type="box" pos="-0.5 0.05 -0.39" size="0.03 0.25 0.36" rgba="0.5 0.38 0.26 1"/>
      <geom name="leg_r" class="visual" type="box" pos="0.5 0.05 -0.39" size="0.03 0.25 0.36" rgba="0.5 0.38 0.26 1"/>

      <!-- cabinet (left back): the block shelf is its top (z = 0.16), the sliding door runs along
           its front face (y = 0.165) between x centre -0.385 (closed) and -0.185 (open). -->
      <body name="cabinet" pos="-0.28 0.26 0">
        <geom name="shelf" class="fixedpart" type="box" pos="0 0 0.15" size="0.22 0.09 0.01" rgba="0.85 0.85 0.8 1"/>
        <geom name="cab_left" class="fixedpart" type="box" pos="-0.21 0 0.07" size="0.01 0.09 0.07"/>
        <geom name="cab_right" class="fixedpart" type="box" pos="0.21 0 0.07" size="0.01 0.09 0.07"/>
        <geom name="cab_back" class="fixedpart" type="box" pos="0 0.085 0.07" size="0.2 0.005 0.07"/>
        <geom name="shelf_back" class="fixedpart" type="box" pos="0 0.085 0.19" size="0.22 0.005 0.03" rgba="0.85 0.85 0.8 1"/>
        <body name="door" pos="-0.105 -0.1 0.075">
          <joint name="door" type="slide" axis="1 0 0" range="0 0.2" damping="8" frictionloss="0.3"/>
          <inertial pos="0 0 0" mass="0.3" diaginertia="0.001 0.001 0.001"/>
          <geom name="door_panel" type="box" size="0.105 0.005 0.068" rgba="0.35 0.55 0.75 1"/>
          <geom name="door_handle" type="box" pos="0 -0.025 0.005" size="0.008 0.02 0.035" rgba="0.2 0.2 0.2 1"/>
        </body>
      </body>

      <!-- drawer (right front) under the desk top; opens towards the robot (-y) up to 0.25. -->
      <body name="drawer" pos="0.25 -0.10 -0.085">
        <joint name="drawer" type="slide" axis="0 -1 0" range="0 0.25" damping="8" frictionloss="0.3"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.005 0.005 0.005"/>
        <geom name="drawer_floor" type="box" pos="0 0 -0.05" size="0.17 0.15 0.005" rgba="0.7 0.6 0.45 1"/>
        <geom name="drawer_front" type="box" pos="0 -0.145 0" size="0.17 0.005 0.045" rgba="0.7 0.6 0.45 1"/>
        <geom name="drawer_back" type="box" pos="0 0.145 0" size="0.17 0.005 0.045" rgba="0.7 0.6 0.45 1"/>
        <geom name="drawer_left" type="box" pos="-0.165 0 0" size="0.005 0.15 0.045" rgba="0.7 0.6 0.45 1"/>
        <geom name="drawer_right" type="box" pos="0.165 0 0" size="0.005 0.15 0.045" rgba="0.7 0.6 0.45 1"/>
        <geom name="drawer_bar" type="box" pos="0 -0.20 0.015" size="0.07 0.006 0.01" rgba="0.2 0.2 0.2 1"/>
        <geom name="drawer_post_l" type="box" pos="-0.064 -0.175 0.015" size="0.006 0.025 0.008" rgba="0.2 0.2 0.2 1"/>
        <geom name="drawer_post_r" type="box" pos="0.064 -0.175 0.015" size="0.006 0.025 0.008" rgba="0.2 0.2 0.2 1"/>
      </body>

      <!-- buttons (right back): pressed amount = joint travel (0 .. 0.015), sprung back. -->
      <body name="button_red" pos="0.12 0.26 0">
        <joint name="red" type="slide" axis="0 0 -1" range="0 0.015" stiffness="100" springref="-0.005" damping="1.5"/>
        <geom name="button_red" type="cylinder" pos="0 0 0.015" size="0.03 0.015" mass="0.02" rgba="0.85 0.1 0.1 1"/>
      </body>
      <body name="button_green" pos="0.24 0.26 0">
        <joint name="green" type="slide" axis="0 0 -1" range="0 0.015" stiffness="100" springref="-0.005" damping="1.5"/>
        <geom name="button_green" type="cylinder" pos="0 0 0.015" size="0.03 0.015" mass="0.02" rgba="0.1 0.7 0.1 1"/>
      </body>
      <body name="button_blue" pos="0.36 0.26 0">
        <joint name="blue" type="slide" axis="0 0 -1" range="0 0.015" stiffness="100" springref="-0.005" damping="1.5"/>
        <geom name="button_blue" type="cylinder" pos="0 0 0.015" size="0.03 0.015" mass="0.02" rgba="0.1 0.2 0.9 1"/>
      </body>
      <geom name="light_panel" class="visual" type="box" pos="0.24 0.34 0.09" size="0.18 0.008 0.05" rgba="0.25 0.25 0.25 1"/>
      <geom name="light_red" class="visual" type="sphere" pos="0.12 0.33 0.09" size="0.025" rgba="0.3 0.05 0.05 1"/>
      <geom name="light_green" class="visual" type="sphere" pos="0.24 0.33 0.09" size="0.025" rgba="0.05 0.25 0.05 1"/>
      <geom name="light_blue" class="visual" type="sphere" pos="0.36 0.33 0.09" size="0.025" rgba="0.05 0.08 0.3 1"/>
    </body>

    <!-- trash bin beside the desk (right). -->
    <body name="bin" pos="0.72 0 -0.45">
      <geom name="bin_floor" type="box" pos="0 0 0" size="0.12 0.12 0.005" rgba="0.3 0.3 0.3 1"/>
      <geom name="bin_l" type="box" pos="-0.12 0 0.1" size="0.005 0.12 0.1" rgba="0.3 0.3 0.3 1"/>
      <geom name="bin_r" type="box" pos="0.12 0 0.1" size="0.005 0.12 0.1" rgba="0.3 0.3 0.3 1"/>
      <geom name="bin_f" type="box" pos="0 -0.12 0.1" size="0.12 0.005 0.1" rgba="0.3 0.3 0.3 1"/>
      <geom name="bin_b" type="box" pos="0 0.12 0.1" size="0.12 0.005 0.1" rgba="0.3 0.3 0.3 1"/>
    </body>

    <!-- the block: 10 x 5 x 5 cm (long axis = local x). -->
    <body name="block" pos="0 -0.05 0.025">
      <freejoint name="block"/>
      <geom name="block" type="box" size="0.05 0.025 0.025" mass="0.1" friction="1 0.01 0.0001" rgba="0.95 0.6 0.1 1"/>
    </body>

    <!-- the gripper: slide x, y, z then hinge yaw, pitch, roll (R = Rz Ry Rx), so the joint
         positions are the state. its origin is the grasp point between the finger pads. -->
    <body name="g_x">
      <joint name="gx" type="slide" axis="1 0 0" range="-0.55 0.6" damping="80" armature="0.5"/>
      <inertial pos="0 0 0" mass="0.05" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="g_y">
        <joint name="gy" type="slide" axis="0 1 0" range="-0.6 0.42" damping="80" armature="0.5"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="1e-4 1e-4 1e-4"/>
        <body name="g_z">
          <joint name="gz" type="slide" axis="0 0 1" range="-0.12 0.4" damping="80" armature="0.5"/>
          <inertial pos="0 0 0" mass="0.05" diaginertia="1e-4 1e-4 1e-4"/>
          <body name="g_yaw">
            <joint name="gyaw" type="hinge" axis="0 0 1" range="-3.1416 3.1416" damping="2" armature="0.02"/>
            <inertial pos="0 0 0" mass="0.02" diaginertia="1e-4 1e-4 1e-4"/>
            <body name="g_pitch">
              <joint name="gpitch" type="hinge" axis="0 1 0" range="-0.6 0.6" damping="2" armature="0.02"/>
              <inertial pos="0 0 0" mass="0.02" diaginertia="1e-4 1e-4 1e-4"/>
              <body name="hand">
                <joint name="groll" type="hinge" axis="1 0 0" range="-1.6 1.6" damping="2" armature="0.02"/>
                <geom name="palm" type="box" pos="0 0 0.055" size="0.07 0.015 0.01" mass="0.15" rgba="0.25 0.25 0.28 1"/>
                <geom name="wrist" class="visual" type="cylinder" pos="0 0 0.11" size="0.015 0.045" rgba="0.4 0.4 0.42 1"/>
                <body name="finger_l" pos="-0.008 0 0">
                  <joint name="finger_l" type="slide" axis="-1 0 0" range="0 0.05" damping="3" armature="0.02"/>
                  <geom name="finger_l" type="box" pos="0 0 0.01" size="0.008 0.012 0.035" mass="0.03" friction="1.5 0.02 0.0001" rgba="0.15 0.15 0.15 1"/>
                </body>
                <body name="finger_r" pos="0.008 0 0">
                  <joint name="finger_r" type="slide" axis="1 0 0" range="0 0.05" damping="3" armature="0.02"/>
                  <geom name="finger_r" type="box" pos="0 0 0.01" size="0.008 0.012 0.035" mass="0.03" friction="1.5 0.02 0.0001" rgba="0.15 0.15 0.15 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="finger_l" body2="finger_r"/>
    <!-- the desk is welded to the world, so parent filtering does not apply: the buttons sit in
         the desk top and must not touch it. -->
    <exclude body1="desk" body2="button_red"/>
    <exclude body1="desk" body2="button_green"/>
    <exclude body1="desk" body2="button_blue"/>
    <exclude body1="desk" body2="drawer"/>
    <exclude body1="cabinet" body2="door"/>
  </contact>
  <actuator>
    <position name="gx" joint="gx" kp="2000" ctrlrange="-0.55 0.6" forcerange="-150 150"/>
    <position name="gy" joint="gy" kp="2000" ctrlrange="-0.6 0.42" forcerange="-150 150"/>
    <position name="gz" joint="gz" kp="2000" ctrlrange="-0.12 0.4" forcerange="-150 150"/>
    <position name="groll" joint="groll" kp="40" ctrlrange="-1.6 1.6" forcerange="-10 10"/>
    <position name="gpitch" joint="gpitch" kp="40" ctrlrange="-0.6 0.6" forcerange="-10 10"/>
    <position name="gyaw" joint="gyaw" kp="40" ctrlrange="-3.1416 3.1416" forcerange="-10 10"/>
    <position name="finger_l" joint="finger_l" kp="250" ctrlrange="0 0.05" forcerange="-12 12"/>
    <position name="finger_r" joint="finger_r" kp="250" ctrlrange="0 0.05" forcerange="-12 12"/>
  </actuator>
</mujoco>
)MJCF";
  return xml;
}

}  // namespace mcil::sim
