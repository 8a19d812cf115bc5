"""The offline sensitivity study (docs/model.md §5).

``sweep``  the grid of cases, classified in parallel chunks (resumable; local workers or Dask)
``plots``  the study's and the replay's figures (matplotlib, Agg)
"""
