ckpt_base_path: ./
training:
  seed: 0
  epochs: 1
  batch_size: 4
  save_every_x_epoch: 1
  reconstruct_every_x_batch: 500
  num_reconstruct_samples: 6
  encoder_lr: 1.0e-06
  decoder_lr: 0.0003
  predictor_lr: 0.0005
  action_encoder_lr: 0.0005
img_size: 64
frameskip: 5
concat_dim: 1
normalize_action: true
action_emb_dim: 10
num_action_repeat: 1
proprio_emb_dim: 10
num_proprio_repeat: 1
num_hist: 3
num_pred: 1
has_predictor: true
has_decoder: false
model:
  _target_: models.visual_world_model.VWorldModel
  image_size: 64
  num_hist: 3
  num_pred: 1
  train_encoder: false
  train_predictor: true
  train_decoder: false
debug: false
plan_settings:
  plan_cfg_path: null
  planner:
  - gd
  - cem
  goal_source:
  - dset
  - random_state
  goal_H:
  - 5
  alpha:
  - 0.1
  - 1
env:
  name: wmrobust_synthetic
  args: []
  kwargs: {}
  dataset:
    _target_: generate_dinowm.synthetic_dataset
    data_path: synthetic
    transform:
      _target_: datasets.img_transforms.default_transform
      img_size: 64
  decoder_path: null
  num_workers: 0
encoder:
  _target_: models.dino.DinoV2Encoder
  name: dinov2_vits14
  feature_key: x_norm_patchtokens
action_encoder:
  _target_: models.proprio.ProprioceptiveEmbedding
  num_frames: 1
  tubelet_size: 1
  use_3d_pos: false
proprio_encoder:
  _target_: models.proprio.ProprioceptiveEmbedding
  num_frames: 1
  tubelet_size: 1
  use_3d_pos: false
decoder:
  _target_: models.vqvae.VQVAE
  channel: 384
  n_embed: 2048
  n_res_block: 4
  n_res_channel: 128
  quantize: false
predictor:
  _target_: models.vit.ViTPredictor
  depth: 2
  heads: 2
  mlp_dim: 16
  dropout: 0.1
  emb_dropout: 0
  pool: mean
  dim_head: 8
saved_folder: /tmp/tmp2ytnr7yf/run
effective_batch_size: 4
gpu_batch_size: 4
wandb_run_id: 4vz0thv6
