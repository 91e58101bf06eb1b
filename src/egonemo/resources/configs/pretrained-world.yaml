# The world the packaged model `egonemo-synth` was trained on (docs/pretrained.md):
#   egonemo simulate --config configs/pretrained-world.yaml --out data/pretrained-world --workers 2
# Settings not named here are SimulateConfig's defaults. The demo's short sequences at many
# places (many layouts beat long recordings of few), four times the demo's places, and a LiDAR
# rig drawn per sequence (egonemo.sim.sensors) so the model does not learn one sensor.
locations: 320
sequences_per_location: 2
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
