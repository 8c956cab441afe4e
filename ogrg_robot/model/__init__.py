"""The OGRG network and the Mask-conditioned Grasping Network (paper, Method section).

Model code knows nothing about robots; ``inference``, ``views`` and ``mgn_grasp`` adapt it to
``ogrg_robot.perception``. Submodules import torch (``config`` and ``inference_config`` do not); this package
file does not, so the CLI can import it cheaply.

    config            presets ("paper", "tiny") and ablations ("-nodepth", "-unidirectional", "-db")
    ogrg              build_ogrg(preset, task) -> OGRG; optimizer_groups
    mgn               build_mgn(preset) -> MGN
    losses            rgs_loss, rga_loss, mgn_loss
    preprocess        prepare_frame, tokenize, letterbox helpers (shared by training and inference)
    checkpoint        save_checkpoint, load_ogrg, load_mgn (safetensors + config)
    inference_config  InferenceConfig: the grounder's and the MGN's inference options, their defaults
    inference         OGRGGrounder (the network as a grounder), load_grounder
    views             FlipViewsGrounder (the test-time flipped views, a wrapper around OGRGGrounder), with_views
    mgn_grasp         MGNGraspPredictor (the MGN as a grasp predictor), load_predictor
    info              model_info(preset) -> table of parameters and MACs
"""
