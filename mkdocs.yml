site_name: csfc
site_description: Scallop-driven five-axis finishing paths on curvilinear space-filling curves
repo_name: csfc
theme:
  name: material
nav:
  - Home: index.md
  - Job file reference: job-file.md
  - Writing plugins: plugins.md
  - Hook reference: hooks.md
