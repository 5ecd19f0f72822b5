"""The serial protocol that carries intents to the wheelchair's motor microcontroller."""
