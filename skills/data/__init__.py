"""Demonstration data: episodes, folders of them, action chunks, normalisation, readers.

- `episodes`: `EpisodeData` and the ACT-layout hdf5 format (atomic write, validating read).
- `dataset`: the episodes of one folder and their fingerprint.
- `chunks`: action-chunk indices with the padding mask.
- `normalize`: `NormStats` of states and actions.
- `proprio`: the policy state of a recorded qpos (our robot: no world position or yaw).
- `texts`: the planner's object words per scene, one source for recording and deploy.
- `relabel`: rewrite stored texts of recorded episodes (`python -m skills.data.relabel DIR`).
- `synthetic`: a learnable toy dataset for smoke runs and tests.
- `lerobot`: LeRobotDataset v2.0 / v2.1 / v3.0 -> `EpisodeData`, and ours -> v3.0.
"""
