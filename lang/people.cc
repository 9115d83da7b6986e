#include "lang/people.h"

#include <stdexcept>

namespace mcil::lang {

namespace {

// written by hand, one task at a time, the way people type at a robot (the paper's Table 5 gives
// the flavour): filler words, odd word orders, questions, fragments, casing, punctuation and
// typos. the words are mostly ones the grammar knows, the phrasings are not (tested:
// tests/lang/people_test.cc). never change a line once figures have been reported on it; add a
// new set instead.
const std::vector<std::string> kPeople[sim::kNumTasks] = {
    // open_sliding: the cabinet's sliding door, opened by sliding it to the right
    {"ok so slide that door over to the right", "hey robot, open up the cabinet door!", "the cabinet door, open it",
     "can you get that door open", "door to the right", "push the sliding door all the way right",
     "opne the sliding door", "move the door right so the cabinet is open", "i need the cabinet open",
     "slide the door open, all the way"},
    // close_sliding
    {"ok shut the sliding door", "let's close the door on the cabinet", "Slide that door back to the left.",
     "the door... close it", "door to the left", "would you mind closing the sliding door", "clsoe the door",
     "push the cabinet door all the way left", "move the sliding door left until its closed",
     "cabinet door closed please, thanks"},
    // open_drawer
    {"pull the drawer.", "open up the drawer", "Drawer open", "would you pull the drawer out for me",
     "grab the handle of the drawer and pull", "ok open the drawr", "pull that drawer out towards you",
     "the drawer, open it", "i want the drawer open now", "get that drawer open"},
    // close_drawer
    {"push the drawer shut", "close that drawer please.", "Drawer closed", "ok push that drawer back in",
     "would you mind closing the drawer", "shut the drawer", "push in the drawr", "the drawer, close it",
     "slide the drawer back in all the way", "let's close up the drawer"},
    // grasp_flat
    {"pick that block up", "grab that block off the table", "Pick up the little cube", "can you lift that block up",
     "take hold of the block and lift it", "block: pick it up", "pik up the block",
     "lift up the cube from the desk a bit", "ok grab the object lying there",
     "go get the block and hold it up in the air"},
    // grasp_lift
    {"take that block out of the drawer", "get the cube out of that drawer and onto the table",
     "Lift the block from the drawer up onto the desk", "the block in the drawer, take it out",
     "can you grab the block from inside the drawer", "pull the object out of the drawer and set it on the desk",
     "take teh block out of the drawer", "grab the cube thats in the drawer",
     "ok lets get that block out of the drawer", "fish the block out of the drawer"},
    // grasp_upright
    {"pick up the block that's standing", "grab the cube that is standing up there", "Lift the upright block up high",
     "the block standing on the table, pick it up", "can you grab the block while its upright",
     "take the upright object off the table", "pick up the uprigth block", "ok lift the block standing on its end",
     "grab that standing block and lift it", "get the vertical block off the table"},
    // knock
    {"knock that block over", "push the standing block so it falls over", "Knock it down!",
     "make that upright block fall", "can you tip the block onto its side", "ok knock the cube down flat",
     "knock teh block down", "the standing block, push it over", "lay that block down on its side",
     "block is standing, knock it over"},
    // pull_out_shelf
    {"take that block out of the shelf", "get the cube out of that cabinet",
     "Pull the block out of the shelf for me, thanks", "the block in the shelf, take it out",
     "can you get the block out from the cabinet", "drag the object out of the shelf and onto the table",
     "pull teh block out of the shelf", "ok lets get the block out of the shelf",
     "reach in the cabinet and pull the cube out", "take the block out off the shelf"},
    // put_in_shelf
    {"put that block in the shelf", "place the cube inside of the cabinet", "Put the block up into the shelf please",
     "can you put the block away in that cabinet", "the block goes in the shelf", "ok move that object into the shelf",
     "put teh block in the shelf", "pick up the block and put it away in the cabinet please",
     "slide that cube into the shelf", "store the block in the shelf"},
    // push_red
    {"press the red button, then let go", "push red", "Hit the red button!", "can you press that red button",
     "the red button, press it", "ok the red one, push it", "press the red buton", "red light on please",
     "go over and press the red button", "red button please"},
    // push_green
    {"press the green button, then let go", "push green", "Hit the green button!", "can you press that green button",
     "the green button, press it", "ok the green one, push it", "press the gren button", "green light on please",
     "go over and press the green button", "green button please"},
    // push_blue
    {"press the blue button, then let go", "push blue", "Hit the blue button!", "can you press that blue button",
     "the blue button, press it", "ok the blue one, push it", "press the blue buttn", "blue light on please",
     "go over and press the blue button", "blue button please"},
    // rotate_left
    {"rotate that block left", "turn the cube a bit to the left please", "Spin the block counterclockwise",
     "can you turn that block left", "the block, rotate it to the left", "ok twist the block left",
     "rotate teh block to the left", "turn the object counterclockwise a bit", "give that block a turn to the left",
     "turn the block left by about 90 degrees"},
    // rotate_right
    {"rotate that block right", "turn the cube a bit to the right please", "Spin the block clockwise",
     "can you turn that block right", "the block, rotate it to the right", "ok twist the block right",
     "rotate teh block to the right", "turn the object clockwise a bit", "give that block a turn to the right",
     "turn the block right by about 90 degrees"},
    // sweep: the block swept off the desk into the open drawer
    {"drag the object into the drawer there", "push that block into the drawer", "Sweep the cube off into the drawer",
     "can you push the block in the open drawer", "the block, sweep it into the drawer",
     "ok get the block into the open drawer", "sweep teh block into the drawer",
     "push the cube off the table and down into the drawer", "put the block in the drawer by sliding it",
     "block into drawer"},
    // sweep_left
    {"push that block to the left", "slide the cube left a bit please", "Sweep the block over to the left hand side!",
     "can you move that block to the left", "the block, push it left", "ok drag the object over to the left",
     "push teh block left", "move the cube over to the left side of the table", "sweep the block leftwards",
     "block to the left"},
    // sweep_right
    {"push that block to the right", "slide the cube right a bit please",
     "Sweep the block over to the right hand side!", "can you move that block to the right", "the block, push it right",
     "ok drag the object over to the right", "push teh block right",
     "move the cube over to the right side of the table", "sweep the block rightwards", "block to the right"},
};

}  // namespace

const std::vector<std::string>& people_instructions(sim::Task t) {
  const int i = static_cast<int>(t);
  if (i < 0 || i >= sim::kNumTasks) throw std::invalid_argument("people_instructions: bad task");
  return kPeople[i];
}

}  // namespace mcil::lang
