"""Closed-loop evaluation of learned skills in the scenes (`experiments/eval_skill.py`)."""
