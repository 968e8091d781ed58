"""The whole-body command-tracking task: the environment the WBC is trained in, and the pure
observation and action maps its deploy-time step shares.

Modules: `config` (frozen configs), `commands` (command frame and sampling), `kinematics`,
`observation`, `actions`, `rewards` (reward wiring), `env` (`WholeBodyEnv`), `deploy` (the pure
deploy-time step).
"""
