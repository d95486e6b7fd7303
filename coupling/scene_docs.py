"""Regenerate docs/scene.md from the scene schema: .venv/bin/python -m coupling.scene_docs"""
import os

from .scene import schema_markdown

if __name__ == "__main__":
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "docs", "scene.md"), "w") as f:
        f.write(schema_markdown())
    print("wrote docs/scene.md")
