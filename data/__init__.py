"""Records shipped with nanopos (the EMPS benchmark record and its citation): installed as
nanopos_cli._data, so that ``--data emps`` reads it from any folder."""
