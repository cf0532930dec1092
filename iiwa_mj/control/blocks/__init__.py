"""The QP's row blocks: each owns its slice of the preallocated matrices and fills it every tick.

The joint box (:mod:`.box`), the tip step (:mod:`.tip`), the fixture's faces
(:mod:`.faces`), the distance slots (:mod:`.distance`) and stage 2
(:mod:`.stage2`), assembled by :class:`iiwa_mj.control.problem.IncrementProblem`
(mink's tasks and limits, without allocation: docs/controller.md).
"""
