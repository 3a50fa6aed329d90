"""RL agents and the evaluation harness (layer 4: on the environment, controllers and physics).

Training (``python -m agents.train``) and evaluation (``sc-gym evaluate``) land with their own
issue; this package exists now so the layout of SPEC §1 is in place.
"""
