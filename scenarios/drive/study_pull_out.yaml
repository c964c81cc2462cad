# The pull-out on held-out seeds 151-200, once seeds 101-150 had shown that the car setting off
# with the ego less than 1.15 s away cannot be survived with perfect perception (the scene now
# draws 1.2-2.0 s): the oracle, ego-only and the blind planner.
drive:
  scenes: [scenarios/drive/pull_out.yaml]
  seeds: [151, 152, 153, 154, 155, 156, 157, 158, 159, 160, 161, 162, 163, 164, 165, 166, 167,
          168, 169, 170, 171, 172, 173, 174, 175, 176, 177, 178, 179, 180, 181, 182, 183, 184,
          185, 186, 187, 188, 189, 190, 191, 192, 193, 194, 195, 196, 197, 198, 199, 200]
  sources: [truth-all, none, blind]
