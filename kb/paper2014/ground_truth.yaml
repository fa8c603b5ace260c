# Ground-truth affordances for the simulated teacher of the active-learning test and notebook
# (tests/knowledge/test_active_learning.py, notebooks/07_active_learning.ipynb). Not part of the pack's
# demonstrations: load_pack never reads this file.
#
# Written down by common sense before any experiment was run, and not tuned to its result. The
# four pack objects follow the paper where it states a label (Fig. 4 and 6: the mashed potato box
# is the negative example for pouring; Fig. 5: store and shake are demonstrated on all four), the
# sixteen YCB objects (../shared/datasets/ycb) follow everyday use:
#   pour  - a container whose contents come out by tipping it
#   shake - shaken in use, to dispense or mix what is inside
#   store - a stocked good that stands upright on a pantry shelf
# Each entry: [afforded, one-line reason].
format: gxprob-ground-truth/1
tasks: [pour, shake, store]
objects:
  mashed potato cuboid:
    pour: [false, "the paper's negative example for pouring (Fig. 4, 6)"]
    shake: [true, "the paper demonstrates shaking on it (Fig. 5)"]
    store: [true, "a food box stands on a shelf (Fig. 5)"]
  cleaning spray cylinder:
    pour: [true, "the paper's positive example for pouring (Fig. 4)"]
    shake: [true, "a spray bottle is shaken before use (Fig. 5)"]
    store: [true, "a bottle stands on a shelf (Fig. 5)"]
  salt cylinder:
    pour: [true, "salt pours from its spout (Fig. 5)"]
    shake: [true, "a salt shaker is shaken (Fig. 5)"]
    store: [true, "a salt canister stands on a shelf (Fig. 5)"]
  salt cuboid:
    pour: [true, "the paper's positive example for pouring (Fig. 4)"]
    shake: [true, "a salt shaker is shaken (Fig. 5)"]
    store: [true, "a salt box stands on a shelf (Fig. 5)"]
  YcbBanana:
    pour: [false, "a banana holds nothing to pour"]
    shake: [false, "nothing to dispense by shaking a banana"]
    store: [false, "fruit lies in a bowl, it does not stand on a shelf"]
  YcbChipsCan:
    pour: [true, "chips are tipped out of the can"]
    shake: [false, "a chips can is not shaken in use"]
    store: [true, "a stocked can stands on a shelf"]
  YcbCrackerBox:
    pour: [true, "crackers are tipped out of the box"]
    shake: [false, "a cracker box is not shaken in use"]
    store: [true, "a food box stands on a shelf"]
  YcbFoamBrick:
    pour: [false, "a solid foam brick holds nothing"]
    shake: [false, "nothing inside to shake"]
    store: [false, "a toy brick, not a stocked good"]
  YcbGelatinBox:
    pour: [true, "gelatin powder is tipped out of its box"]
    shake: [false, "a gelatin box is not shaken in use"]
    store: [true, "a food box stands on a shelf"]
  YcbHammer:
    pour: [false, "a tool holds nothing"]
    shake: [false, "a hammer is swung, not shaken"]
    store: [false, "a tool lies in a toolbox"]
  YcbMasterChefCan:
    pour: [true, "coffee is tipped out of the can"]
    shake: [false, "a coffee can is not shaken in use"]
    store: [true, "a stocked can stands on a shelf"]
  YcbMediumClamp:
    pour: [false, "a tool holds nothing"]
    shake: [false, "a clamp is not shaken"]
    store: [false, "a tool lies in a toolbox"]
  YcbMustardBottle:
    pour: [true, "mustard comes out of the bottle by tipping it"]
    shake: [true, "a sauce bottle is shaken before use"]
    store: [true, "a bottle stands on a shelf"]
  YcbPear:
    pour: [false, "a pear holds nothing to pour"]
    shake: [false, "nothing to dispense by shaking a pear"]
    store: [false, "fruit lies in a bowl, it does not stand on a shelf"]
  YcbPottedMeatCan:
    pour: [false, "potted meat is scooped out, not poured"]
    shake: [false, "a meat can is not shaken in use"]
    store: [true, "a stocked can stands on a shelf"]
  YcbPowerDrill:
    pour: [false, "a tool holds nothing"]
    shake: [false, "a drill is not shaken"]
    store: [false, "a tool lies in a toolbox"]
  YcbScissors:
    pour: [false, "a tool holds nothing"]
    shake: [false, "scissors are not shaken"]
    store: [false, "scissors lie in a drawer"]
  YcbStrawberry:
    pour: [false, "a strawberry holds nothing to pour"]
    shake: [false, "nothing to dispense by shaking a strawberry"]
    store: [false, "fruit goes in a bowl or the fridge"]
  YcbTennisBall:
    pour: [false, "a ball holds nothing"]
    shake: [false, "a ball is thrown, not shaken"]
    store: [false, "a ball rolls off a shelf"]
  YcbTomatoSoupCan:
    pour: [true, "soup is poured out of the opened can"]
    shake: [false, "a soup can is not shaken in use"]
    store: [true, "a stocked can stands on a shelf"]
