"""The FastAPI job service: app, store, executors, routes and the dashboard."""

__all__: list[str] = []
