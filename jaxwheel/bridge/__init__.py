"""Deployment on the wheelchair PC: WHILL serial protocol, simulated chair, exported controller,
and the runtime bridge (console scripts ``jaxwheel-export``, ``jaxwheel-chair-sim``,
``jaxwheel-bridge``). See docs/bridge.md."""
