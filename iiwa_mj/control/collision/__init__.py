"""Collision pairs, their velocity-damper rows, the proofs that leave pairs out, and the loop's guard."""
