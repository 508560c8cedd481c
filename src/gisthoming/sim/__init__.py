"""Closed-loop teach-and-repeat in MuJoCo (optional extra ``sim``)."""
