"""The OMM readers (tradespace.mission.omm): CSV and XML read as the same objects' TLEs, with
broken records skipped at their lines."""

from __future__ import annotations

import numpy as np
from catalog_files import OBJECTS, omm_fields, three_line, write_catalog

from tradespace.mission.catalog import Catalog, read_catalog


def _assert_same_as_tle(catalog: Catalog, tle: Catalog) -> None:
    assert [entry.name for entry in catalog.entries] == [entry.name for entry in tle.entries]
    for a, b in zip(catalog.entries, tle.entries, strict=True):
        assert (a.norad_id, a.epoch) == (b.norad_id, b.epoch)
        np.testing.assert_allclose(a.elements.as_array(), b.elements.as_array(), rtol=1e-9, atol=0)
        assert a.elements.a != b.elements.a  # the extra digits were read, not rounded to the TLE's


def test_omm_csv_agrees_with_tle(tmp_path):
    tle = read_catalog(write_catalog(tmp_path, three_line(), "three.txt"))
    rows = [omm_fields(kw, name) for name, kw in OBJECTS.items()]
    header = list(rows[0])
    bad_e = {**rows[1], "NORAD_CAT_ID": "90001", "OBJECT_NAME": "HYPERBOLIC", "ECCENTRICITY": "1.2"}
    bad_n = {**rows[1], "NORAD_CAT_ID": "90002", "OBJECT_NAME": "JUNK", "MEAN_MOTION": "fast"}
    out = [",".join(header)]
    for row in (rows[0], bad_e, rows[1], rows[2], bad_n, rows[3]):
        out.append(",".join(f'"{row[k]}"' if "," in row[k] else row[k] for k in header))
    out.insert(4, "")  # a blank line between rows
    out.insert(0, "")  # and one before the header
    catalog = read_catalog(
        write_catalog(tmp_path, out, "objects.dat", newline="\r\n")
    )  # content, not extension
    assert catalog.format == "omm-csv"
    _assert_same_as_tle(catalog, tle)
    assert [entry.line for entry in catalog.entries] == [3, 5, 7, 9]
    assert [err.line for err in catalog.errors] == [4, 8]
    assert "eccentricity" in catalog.errors[0].reason and "MEAN_MOTION" in catalog.errors[1].reason


def test_omm_xml_agrees_with_tle(tmp_path):
    tle = read_catalog(write_catalog(tmp_path, three_line(), "three.txt"))

    def omm_element(fields: dict[str, str]) -> list[str]:
        meta = ("OBJECT_NAME", "OBJECT_ID")
        mean = (
            "EPOCH",
            "MEAN_MOTION",
            "ECCENTRICITY",
            "INCLINATION",
            "RA_OF_ASC_NODE",
            "ARG_OF_PERICENTER",
            "MEAN_ANOMALY",
        )
        tle_params = (
            "EPHEMERIS_TYPE",
            "CLASSIFICATION_TYPE",
            "NORAD_CAT_ID",
            "ELEMENT_SET_NO",
            "REV_AT_EPOCH",
            "BSTAR",
            "MEAN_MOTION_DOT",
            "MEAN_MOTION_DDOT",
        )

        def tags(keys):
            return "".join(f"<{k}>{fields[k]}</{k}>" for k in keys)

        return [
            '<omm id="CCSDS_OMM_VERS" version="2.0">',
            "<header><CREATION_DATE/><ORIGINATOR/></header>",
            (
                f"<body><segment><metadata>{tags(meta)}<CENTER_NAME>EARTH</CENTER_NAME>"
                "<REF_FRAME>TEME</REF_FRAME><TIME_SYSTEM>UTC</TIME_SYSTEM>"
                "<MEAN_ELEMENT_THEORY>SGP4</MEAN_ELEMENT_THEORY></metadata>"
            ),
            f"<data><meanElements>{tags(mean)}</meanElements>",
            f"<tleParameters>{tags(tle_params)}</tleParameters></data></segment></body>",
            "</omm>",
        ]

    rows = [omm_fields(kw, name) for name, kw in OBJECTS.items()]
    broken = omm_element({**rows[0], "NORAD_CAT_ID": "90003"})
    broken[3] = broken[3].replace("</ECCENTRICITY>", "")  # not well-formed
    no_params = omm_element({**rows[0], "NORAD_CAT_ID": "90004"})
    no_params[4] = (
        no_params[4].split("<tleParameters>")[0] + "</data></segment></body>"
    )  # well-formed, incomplete
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            '<ndm xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
            'xsi:noNamespaceSchemaLocation="https://sanaregistry.org/r/ndmxml_unqualified/ndmxml-2.0.0-master-2.0.xsd">'
        ),
    ]
    starts = []
    for element in (
        omm_element(rows[0]),
        omm_element(rows[1]),
        broken,
        no_params,
        omm_element(rows[2]),
        omm_element(rows[3]),
    ):
        starts.append(len(out) + 1)
        out += element
    out.append("</ndm>")
    catalog = read_catalog(write_catalog(tmp_path, out, "objects.xml"))
    assert catalog.format == "omm-xml"
    _assert_same_as_tle(catalog, tle)
    assert [entry.line for entry in catalog.entries] == [starts[0], starts[1], starts[4], starts[5]]
    assert [err.line for err in catalog.errors] == [starts[2], starts[3]]
    assert f"XML (file line {starts[2] + 3})" in catalog.errors[0].reason
    assert catalog.errors[1].reason.startswith(
        "no <tleParameters> in the <omm> element"
    )  # not "'NoneType' ..."
    assert (catalog.errors[1].norad_id, catalog.errors[1].name) == (
        None,
        rows[0]["OBJECT_NAME"],
    )  # the id was in it


def test_an_omm_xml_name_with_a_newline_is_one_line(tmp_path):
    """OBJECT_NAME 'A&#10;META_START&#9;B' (a newline and a tab as XML character references) is
    read as one line, 'A META_START B': no control character reaches an export or a table."""
    row = omm_fields(OBJECTS["VANGUARD 1"], "VANGUARD 1")
    fields = "".join(f"<{k}>{v}</{k}>" for k, v in row.items() if k != "OBJECT_NAME")
    text = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ndm><omm id="CCSDS_OMM_VERS" version="2.0"><header/><body><segment><metadata>',
        "<OBJECT_NAME>A&#10;META_START&#9;B&#13;&#x85;C</OBJECT_NAME></metadata>",
        f"<data><meanElements>{fields}</meanElements><tleParameters/></data>",
        "</segment></body></omm></ndm>",
    ]
    catalog = read_catalog(write_catalog(tmp_path, text, "names.xml"))
    assert catalog.format == "omm-xml"
    assert [entry.name for entry in catalog.entries] == ["A META_START B C"], catalog.errors
