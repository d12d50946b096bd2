"""The simulator room: the campus world and every sensor of the truck, as bus nodes.

Plain API for tests and scoring: :class:`~forkpilot.sim.world.World`,
:func:`~forkpilot.sim.scenario.load_scenario`, :func:`~forkpilot.sim.camera.render_camera`,
:func:`~forkpilot.sim.infrared.render_ir`, :func:`~forkpilot.sim.ultrasonic.sonar_arrivals`,
:class:`~forkpilot.sim.truck.TruckModel`; the node is :class:`~forkpilot.sim.nodes.SimulatorNode`.
"""
