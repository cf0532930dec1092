"""The controller: the increment QP's parts, OSQP, the command, the recovery and the collision rows."""
