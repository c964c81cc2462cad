# The closed loop's floor and ceiling on held-out seeds 101-150 (seeds 1-6 were used to stage
# the scenes): the oracle (truth-all), ego-only (none) and nothing at all (blind) on every
# typology, at the scenes' own channel.
drive:
  scenes:
    - scenarios/drive/stopped_lead.yaml
    - scenarios/drive/crossing.yaml
    - scenarios/drive/left_turn.yaml
    - scenarios/drive/pull_out.yaml
  seeds: [101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117,
          118, 119, 120, 121, 122, 123, 124, 125, 126, 127, 128, 129, 130, 131, 132, 133, 134,
          135, 136, 137, 138, 139, 140, 141, 142, 143, 144, 145, 146, 147, 148, 149, 150]
  sources: [truth-all, none, blind]
