# The world of the second stage of the packaged model `egonemo-synth` (docs/pretrained.md,
# configs/pretrained-canonical.yaml): configs/pretrained-world.yaml with 1,280 places of one
# recording each. A place's layout follows from the seed and its index, so its first 320 places
# are the first stage's.
#   egonemo simulate --config configs/pretrained-world-1280.yaml --out data/world-1280 --workers 2
locations: 1280
sequences_per_location: 1
duration_s: 16.0
seed: 0
splits:
  # cafe and doorway are never trained on (held-out families); a tenth of the other places
  # are new places; a tenth of the training places lend their last sequence to the known test
  test_families: [cafe, doorway]
  test_unknown_fraction: 0.1
  test_known_fraction: 0.1
crowd:
  max_walkers: 45
  # world v2, the world these models were trained on (egonemo.sim.crowd.WORLD_V2): everyone
  # keeps right, popularity from kind and width with 15 % noise, no direction of traffic
  keep_side: right
  style_noise: 0.15
  traffic:
    compliance_range: [1.0, 1.0]
    direction_weights: [0.0, 0.0, 1.0]
    direction_tilt_sigma: 0.0
    shuttle_share_range: [0.0, 0.0]
  bursts:
    start_range_s: [0.0, 6.0]
sensors:
  # JRDB's two VLP-16s twice as often as each of the others
  rigs: [jrdb, jrdb, vlp16, hdl32, os1-64]
  height_offset_range_m: [-0.3, 0.5]
  tilt_std_deg: 1.0
  azimuth_step_scale_range: [0.75, 2.0]
  dropout_range: [0.0, 0.1]
