title: "Learning Forceful Manipulation Skills — a simulated replication"
author: "The lfd team"
copyright: "2026"
logo: ""
only_build_toc_files: true

execute:
  execute_notebooks: cache
  timeout: 900
  raise_on_error: true
  allow_errors: false
  stderr_output: show

parse:
  myst_enable_extensions:
    - amsmath
    - dollarmath
    - colon_fence
    - deflist

sphinx:
  extra_extensions:
    - sphinx-mathjax-offline   # MathJax bundled: pages render math offline
    - sphinx_exercise          # exercises and solutions (What to try)
  config:
    nb_execution_show_tb: true
    nb_merge_streams: true
    html_show_copyright: false
    suppress_warnings: ["mystnb.unknown_mime_type"]
    html_theme_options:
      use_download_button: true
      use_repository_button: false
      home_page_in_toc: true

latex:
  latex_documents:
    targetname: book.tex

html:
  use_issues_button: false
  use_repository_button: false
