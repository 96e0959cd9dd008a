def write_oracle_store(*a, **k): raise NotImplementedError
