// the playroom's action space, header-only: 8 absolute targets (gripper position 3, euler 3,
// two finger openings), in this order, clipped to [kActionLo, kActionHi] by sim::Env (the
// actuators' ctrlrange in playroom_xml.cc). model/ codes actions over the same range without
// linking the simulator.
#pragma once

namespace mcil::sim {

// roll reaches +-90 deg so a held block can be stood on its end; pitch stays small.
inline constexpr float kActionLo[8] = {-0.55f, -0.6f, -0.12f, -1.6f, -0.6f, -3.1416f, 0.0f, 0.0f};
inline constexpr float kActionHi[8] = {0.6f, 0.42f, 0.4f, 1.6f, 0.6f, 3.1416f, 0.05f, 0.05f};

}  // namespace mcil::sim
