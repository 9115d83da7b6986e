// the playroom's geometry as the oracles (tasks.cc), the scripted skills (actors/skills.cc), the
// annotator and the synthetic windows (lang/annotator.cc, lang/synth.cc) use it, each number
// written once. every one is a fact of the MJCF in playroom_xml.cc (or a stated sum of a few), and
// tests/sim/scene_facts_test.cc checks each against the compiled model by name: moving a part of
// the scene without updating this file fails that test.
//
// frame and units as playroom_xml.cc: x right, y away from the robot, z up, the desk top at z = 0,
// metres; world positions with the door and drawer closed and the buttons up. the values are float
// literals on purpose, none computed from another: the scripted play, and so the recorded data,
// depend on their exact bits.
#pragma once

namespace mcil::sim {

// --- the block: body "block", geom "block", a 10 x 5 x 5 cm box, long axis = local x ---
inline constexpr float kBlockHalf[3] = {0.05f, 0.025f, 0.025f};  // geom size (half extents, local x y z)
inline constexpr float kBlockHalfLong = kBlockHalf[0];           // centre height of an upright block
inline constexpr float kBlockHalfShort = kBlockHalf[1];          // centre height of a flat block

// --- the desk: geom "desk_top", its top at z = 0 ---
inline constexpr float kDeskYLo = -0.25f, kDeskYHi = 0.35f;  // front and back edges (pos.y -/+ size.y)
// 2 cm inside the desk top's side edges (size.x 0.55, where the rims stand): a block centre
// within it is over the desk (oracles), and a sideways push keeps the block's edge within it (skills).
inline constexpr float kDeskUsableX = 0.53f;

// --- the cabinet: body "cabinet"; its top, geom "shelf", is the block shelf ---
inline constexpr float kCabXLo = -0.50f, kCabXHi = -0.06f;  // shelf x -/+ size.x
inline constexpr float kCabYLo = 0.17f, kCabYHi = 0.35f;    // shelf y -/+ size.y
inline constexpr float kShelfTopZ = 0.16f;                  // shelf z + size.z

// --- the sliding door: body "door", slide joint "door" along +x, 0 = closed ---
inline constexpr float kDoorTravel = 0.20f;  // joint range [0, 0.2]: fully open
// centre of geom "door_handle" with the door closed; its x moves with the door (kDoorHandleX0 + door).
inline constexpr float kDoorHandleX0 = -0.385f, kDoorHandleY = 0.135f, kDoorHandleZ = 0.08f;
inline constexpr float kDoorHandleHalfX = 0.008f;  // door_handle size.x

// --- the drawer: body "drawer", slide joint "drawer" along -y, 0 = closed. a y with the suffix 0
// is at drawer = 0 and moves with the drawer: y0 - drawer ---
inline constexpr float kDrawerTravel = 0.25f;                      // joint range [0, 0.25]: fully open
inline constexpr float kDrawerXLo = 0.08f, kDrawerXHi = 0.42f;     // drawer_floor x -/+ size.x
inline constexpr float kDrawerYLo0 = -0.24f, kDrawerYHi0 = 0.04f;  // inner faces of drawer_front, drawer_back
inline constexpr float kDrawerFloorZ = -0.13f;                     // top of drawer_floor
// centre of geom "drawer_bar", the handle.
inline constexpr float kDrawerHandleX = 0.25f, kDrawerHandleY0 = -0.30f, kDrawerHandleZ = -0.07f;
inline constexpr float kDrawerBarFrontY0 = -0.306f;  // the bar's front face (y - size.y)
// the grasp point's y when a finger (kFingerHalfDepth) touches the bar: on its front face, to push
// the drawer closed; on its back face (y + size.y = -0.294), to pull it open.
inline constexpr float kDrawerPushY0 = -0.318f, kDrawerHookY0 = -0.282f;
// halfway between the bar's back face and the front face of drawer_front (-0.25): where the
// fingers go down to hook the bar.
inline constexpr float kDrawerHookEntryY0 = -0.272f;

// --- the buttons: bodies "button_red", "button_green", "button_blue" in a row along x, slide
// joints "red", "green", "blue" pressed downwards ---
// body x in scene order red, green, blue (the state's order is red, blue, green: env.h).
inline constexpr float kButtonX[3] = {0.12f, 0.24f, 0.36f};
inline constexpr float kButtonY = 0.26f;
inline constexpr float kButtonTopZ = 0.03f;     // top of a button that is up (geom z + half height)
inline constexpr float kButtonTravel = 0.015f;  // joint range [0, 0.015]
// the row as the annotator's reach targets and the synthetic push windows compute it:
// kButtonX[0] + i * kButtonPitch (i: 0 red, 1 green, 2 blue). for blue this is 0.35999998f, one
// float below kButtonX[2] = 0.36000001f (the skills' and the synthetic reach windows' value);
// both are kept so that what is annotated and played stays bit for bit what it was.
inline constexpr float kButtonPitch = 0.12f;
constexpr float button_row_x(int i) { return kButtonX[0] + kButtonPitch * static_cast<float>(i); }

// --- the gripper's fingers: bodies and geoms "finger_l", "finger_r" ---
inline constexpr float kFingerHalfDepth = 0.012f;  // finger geom size.y (along the gripper's y)
// closed fingers' outer faces either side of the grasp point (body offset 0.008 + size.x 0.008).
inline constexpr float kFingersClosedHalfX = 0.016f;

}  // namespace mcil::sim
