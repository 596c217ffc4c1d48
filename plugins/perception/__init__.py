"""Built-in perception models: object phrase + camera frame -> mask."""
