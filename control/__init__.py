"""Control of the kangaroo robot (installed as kangaroo_pin.control): the gait database, trajectories, tail law,
the belief model and pitch QP, the mode policies and the 500 Hz controller (docs/control.md has the map)."""
