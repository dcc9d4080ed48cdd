"""Profiles: which one is chosen, and that each is larger than the one before."""

import pytest

from ldpend.config import PROFILES, get_profile


def test_the_name_wins_over_the_environment_which_wins_over_the_default(monkeypatch):
    monkeypatch.delenv("LDPEND_PROFILE", raising=False)
    assert get_profile().name == "book"
    monkeypatch.setenv("LDPEND_PROFILE", "test")
    assert get_profile() is PROFILES["test"]
    assert get_profile("full") is PROFILES["full"]


@pytest.mark.parametrize("name,env", [("fast", None), (None, "Book"), (None, "")])
def test_an_unknown_profile_is_refused_naming_the_choices(monkeypatch, name, env):
    if env is None:
        monkeypatch.delenv("LDPEND_PROFILE", raising=False)
    else:
        monkeypatch.setenv("LDPEND_PROFILE", env)
    with pytest.raises(ValueError, match=r"profile must be one of \['book', 'full', 'test'\]"):
        get_profile(name)


def test_profiles_grow_from_test_to_book_to_full():
    test, book, full = (PROFILES[k].as_dict() for k in ("test", "book", "full"))
    for key in test:
        if key not in ("name", "chunk_size"):
            assert test[key] < book[key] <= full[key], key
