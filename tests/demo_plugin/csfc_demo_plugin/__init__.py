"""A throwaway third-party csfc plugin package used by the registry tests."""
