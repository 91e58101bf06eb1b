# The packaged model `egonemo-synth` (docs/pretrained.md): `egonemo-synth-v2` (world v2, where
# everyone keeps right) fine-tuned on world v3, where what a scan cannot show is drawn per place
# (configs/pretrained-world-v3.yaml: the same 1,280 layouts with their conventions, compliance,
# popularity, direction of traffic and trips between spots drawn), every scan read in its
# canonical frame as before, at the second stage's learning rate:
#   egonemo simulate --config configs/pretrained-world-v3.yaml --out data/world-v3 --workers 2
#   egonemo preprocess --data data/world-v3 --out data/cache-v3 --workers 2
#   egonemo train --config configs/pretrained-v3.yaml --data data/cache-v3 --out runs/pretrained-v3
# Resumable: the same command goes on from the run's last checkpoint. last.ckpt is what ships.
experiment:
  # The preset this config started from (informational).
  name: motion-gs-freq-pni
  # Seed of initialisation, shuffling, grid sampling and augmentation.
  seed: 0
  # The network.
  model:
    # ``points``: PointPillars on the LiDAR scan; ``occupancy``: a CNN on its 2D occupancy
    # image (the paper's BFF* input).
    input: points
    # Arithmetic of the encoder, backbone and frequency head: ``bfloat16`` runs them under
    # autocast (about 2.5× faster to train on CPUs with AMX, and on recent GPUs; about 7× slower
    # on CPUs without bfloat16 instructions, e.g. AVX2-only ones); ``auto`` is bfloat16 where the
    # device multiplies it natively (AMX or AVX512-BF16, a GPU with bfloat16) and float32
    # elsewhere. The motion head, the geometry frame and every loss stay in float32.
    precision: auto
    # The BEV crop and cells (20 m, 0.2 m → 100 × 100).
    grid:
      # Side of the square crop centred on the sensor, metres (the paper's 20 m × 20 m).
      extent_m: 20.0
      # Side of one BEV cell (= one pillar), metres (the paper's 0.2 m).
      cell_m: 0.2
    # The pillar encoder (used when ``input`` is ``points``).
    pillars:
      # Features per pillar: the pseudo-image depth and the PFN's Linear width.
      channels: 32
      # Points with z outside [lo, hi) in the base frame are dropped (not in the paper; generous,
      # as the floor is about 0.7 m below the base origin: it only removes stray returns).
      z_range_m: [-3.0, 5.0]
      # BatchNorm momentum of the PFN (PointPillars' 0.01: running stats settle in ~100 steps).
      bn_momentum: 0.1
    # The occupancy encoder (used when ``input`` is ``occupancy``).
    occupancy:
      # A cell is occupied if any point lies this high above the floor: the band drops the
      # ground and the ceiling, as the paper's occupancy maps do (the band is not in the paper).
      band_above_floor_m: [0.3, 2.0]
      # The floor height of a scan is the median z of its points below this z quantile (a
      # heuristic: the lowest returns near the robot are mostly floor).
      floor_quantile: 0.1
      # Widths of the 3×3 conv stem that replaces the pillars (not in the paper).
      stem_channels: [32, 64]
    # The 2D BEV backbone.
    backbone:
      # Widths of the blocks at strides 1, 2, 4, … (SECOND/PointPillars' [64, 128, 256]).
      block_channels: [32, 64, 64, 64]
      # 3×3 convs per block (PointPillars' [3, 5, 5]); gives a 12.2 m receptive field.
      block_layers: [1, 2, 2, 2]
      # Width of each block after upsampling back to full resolution.
      up_channels: 16
      # Width of the BEV feature map z (the paper's 64).
      out_channels: 32
      # BatchNorm momentum of the backbone.
      bn_momentum: 0.1
      # 1: the pyramid starts at the BEV resolution (0.2 m). 2 (a lean CPU option, not the
      # paper's): it starts at 0.4 m, its fused features are upsampled bilinearly to the 0.2 m grid
      # for the motion head, and the frequency head runs at 0.4 m with its logits upsampled; the
      # convolutions cost about a quarter.
      output_stride: 2
    # The motion head.
    motion_head:
      # Hidden widths, ReLU after each (the paper's [128, 64]).
      hidden: [128, 64]
      # K, the mixture components per position (the paper's 3).
      num_components: 3
      # Mean speed every component starts at (walking pace; not in the paper).
      init_mean_speed_mps: 1.0
      # Mean headings from raw angles (``angle``, the paper's NeMo-map head) or from 2-vectors
      # (``vector``, a deviation from the paper: continuous where a raw angle jumps at 2π).
      heading: vector
      # Headings in the base frame (``base``, the paper) or relative to a local frame read off
      # the scan's occupancy (``geometry``: structure-tensor axis oriented by the local mass of
      # structure, :mod:`egonemo.model.frame`; a deviation from the paper).
      frame: base
      # Gaussian scale of the geometry frame's structure tensor.
      frame_axis_sigma_m: 1.0
      # Gaussian scale of the occupancy moment that orients the geometry frame.
      frame_moment_sigma_m: 1.5
      # Bins of an auxiliary heading classifier on the same BEV features (0: none, the paper's
      # head; a deviation from the paper, trained by ``loss.heading_aux_weight``).
      heading_aux_bins: 8
    # The frequency head, or null for a model without one (the ``motion`` preset).
    frequency_head:
      # Conv widths (the paper's [128, 64, 64]); a 1×1 conv to one logit follows.
      channels: [32, 32, 32]
      # Conv kernel sizes (the paper's [3, 3, 1]); BatchNorm after all but the last.
      kernels: [3, 3, 1]
    # ``none``: the scan is read as recorded (the paper). ``diagonal-walls`` (a deviation
    # from the paper): every scan, in training and at inference, is turned so that its dominant
    # wall direction lies at 45° to the pillar grid, and the map is turned back
    # (:mod:`egonemo.model.canonical`); training adds a random quarter turn.
    canonical: diagonal-walls
  # The losses.
  loss:
    # Frequency loss: ``none``, ``bce`` (plain), ``pu`` (unbiased PU) or ``pni``.
    frequency: pni
    # Weight of the frequency loss against the motion NLL (not in the paper: 1).
    frequency_weight: 1.0
    # Grid sampling (GS): at most one motion sample per cell per scan and step.
    grid_sampling: true
    # Cell side of grid sampling (not in the paper: the BEV cell).
    grid_sampling_cell_m: 0.2
    # Weight of the auxiliary cross-entropy over heading bins of the moving samples (speed
    # ≥ 0.3 m/s), which gives the encoder a gradient towards direction however broad the
    # mixture is (a deviation from the paper; needs ``model.motion_head.heading_aux_bins``).
    heading_aux_weight: 1.0
    # Use the auxiliary loss only to warm up: its weight falls linearly from
    # ``heading_aux_weight`` to 0 over this many steps (0: the full weight throughout).
    heading_aux_steps: 0
  # The optimiser.
  optim:
    # The optimiser (AdamW).
    optimizer: adamw
    # Learning rate.
    lr: 0.001
    # AdamW weight decay.
    weight_decay: 1.0e-05
    # Scans per batch.
    batch_size: 8
    # Training epochs.
    epochs: 2
    # Learning rate over the run: ``constant`` (the paper states no schedule) or ``cosine``
    # decay to ``lr_final_fraction · lr`` at the last step.
    schedule: cosine
    # Steps of linear warm-up from 0 to ``lr`` (0: none).
    warmup_steps: 50
    # Where the cosine schedule ends, as a fraction of ``lr``.
    lr_final_fraction: 0.05
    # Exponential moving average of the weights with this decay per step (0: none, the
    # paper). Validation, ``best.ckpt`` and the final weights then use the average.
    ema_decay: 0.0
  # Scan selection and augmentation.
  data:
    # Use every n-th LiDAR frame of a sequence as a training scan.
    frame_stride: 20
    # Rotate each training scan and its targets by a random yaw about the sensor.
    random_azimuth_rotation: true
    # Train only on these sequences of the cache's train split (empty: on all of them); the
    # paper's reduced-data "fewer locations" trains on the known test set's places only.
    train_sequences: []
# Data, output folder and Lightning settings.
run:
  # A raw dataset folder (JRDB layout, e.g. written by ``egonemo simulate``) or a cache
  # written by ``egonemo preprocess``.
  data: ''
  # The run folder (checkpoints/, logs/, config.yaml, cache/ for raw data).
  out: runs/pretrained-v3
  # Start from the network weights of this checkpoint (a file that
  # :meth:`egonemo.MoDEstimator.from_checkpoint` reads, or ``pretrained:NAME``) instead of a
  # fresh initialisation: fine-tuning. Its network settings (``experiment.model``, precision
  # and canonical frame aside) must be the run's; the optimiser, the schedule and the step count
  # start afresh.
  # Empty: train from scratch.
  init_from: 'pretrained:egonemo-synth-v2'
  # Stop after this many epochs (default: the experiment's ``optim.epochs``).
  max_epochs: null
  # Train on at most this many scans (for small runs).
  limit_scans: null
  # Training sequences held out for the per-epoch sanity NLL (the paper keeps 5).
  val_sequences: 5
  # DataLoader worker processes (0: load in the training process).
  workers: 0
  # Processes for preprocessing a raw dataset.
  preprocess_workers: 1
  # Lightning accelerator: ``auto``, ``cpu``, ``gpu``...
  accelerator: auto
  # Lightning devices: ``auto``, a count (``4``; ``-1``: all) or a list of indices
  # (``0,1``).
  devices: auto
  # Lightning strategy: ``auto``, ``ddp``...
  strategy: auto
  # Machines for multi-node DDP.
  num_nodes: 1
  # Also refresh ``last.ckpt`` every n optimiser steps, so a kill loses at most these (0:
  # only after each epoch and at the end).
  checkpoint_every_n_steps: 200
  # Show Lightning's progress bar.
  progress_bar: false
