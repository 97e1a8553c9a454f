"""Built-in control laws."""
