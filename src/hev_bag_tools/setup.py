"""ament_python package hev_bag_tools (also pip-installable, editable, into the project's venv)."""
from setuptools import find_packages, setup

package_name = 'hev_bag_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # mcap is a pip dependency (no rosdep key); zstandard/lz4 give chunk compression.
    install_requires=['setuptools', 'mcap>=1.2', 'mcap-ros2-support>=0.5', 'zstandard', 'pyyaml', 'numpy'],
    extras_require={'parquet': ['pyarrow']},
    zip_safe=True,
    maintainer='HEV AECMS maintainers',
    maintainer_email='maintainers@hev-aecms.invalid',
    description='rosbag2-compatible (Jazzy, MCAP) recorder, player and CSV/Parquet export for the HEV graph.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hev_bag_record = hev_bag_tools.record:main',
            'hev_bag_play = hev_bag_tools.play:main',
            'hev-bag-export = hev_bag_tools.export:main',
            'hev-bag-digest = hev_bag_tools.digest:main',
            'hev-bag-reindex = hev_bag_tools.reindex:main',
        ],
    },
)
