"""Whole-project studies: the paper's reproduction and the MuJoCo plant's fidelity to the unicycle."""
