"""Built-in uvservo components, registered through entry points like any third-party plugin."""
