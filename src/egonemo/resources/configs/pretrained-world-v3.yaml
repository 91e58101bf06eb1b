# World v3 of the packaged model `egonemo-synth` (docs/pretrained.md): the same 1,280 layouts as
# configs/pretrained-world-1280.yaml (a place's layout follows from the seed and its index),
# now with what a scan cannot show drawn per place and per recording (egonemo.sim.crowd,
# TrafficConfig: keep right, left or no convention and how many follow it, popularity beyond
# kind and width, whether a room fills or empties, trips between the spots of a room).
#   egonemo simulate --config configs/pretrained-world-v3.yaml --out data/world-v3 --workers 2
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
  bursts:
    start_range_s: [0.0, 6.0]
sensors:
  # JRDB's two VLP-16s twice as often as each of the others
  rigs: [jrdb, jrdb, vlp16, hdl32, os1-64]
  height_offset_range_m: [-0.3, 0.5]
  tilt_std_deg: 1.0
  azimuth_step_scale_range: [0.75, 2.0]
  dropout_range: [0.0, 0.1]
