"""lhd app: the local planning page (Gradio); lhd.app.service holds what it does."""
